//! The SUMO pipeline end to end on a small network: a 3×3 netgenerate grid simulated
//! for 600 s (SUMO 1.28.0 is installed into the cache directory on first use).
//!
//! It needs no GPU and no browser, only Python's venv and the package registry; it
//! fails, never skips, when SUMO cannot be installed.

use prospect_core::geometry::{path_gap, wrap_angle};
use prospect_core::scenario::{CURRENT_STEP, InteractionKind, Point};
use prospect_data::sumo::simulate::{NetSource, SimulationConfig};
use prospect_data::sumo::{RunConfig, run};

#[test]
fn grid_simulation_mines_clean_interactive_pairs() {
    let work = tempfile::tempdir().unwrap();
    let config = RunConfig {
        simulation: SimulationConfig {
            hours: 480.0 / 3600.0,
            seed: 7,
            warmup_s: 120.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let source = NetSource::parse("generated:grid-3x3").unwrap();
    let done = run(&source, work.path(), &config, &|_| {}).expect("the SUMO pipeline runs");
    assert!(
        !done.scenarios.is_empty(),
        "no pair mined in 600 s of a 3×3 grid"
    );
    eprintln!(
        "{} pairs, {} teleport splits",
        done.scenarios.len(),
        done.record.teleport_splits
    );

    // The right of way: the grid's junction lanes carry it, and the minor roads' yield;
    // a shard cut before the format held it gets the same back from the build's files.
    let junction_lanes: Vec<_> = done.scenarios.iter().flat_map(|s| &s.map.lanes).filter(|l| l.is_junction).collect();
    assert!(junction_lanes.iter().all(|l| l.yields_to.is_some()), "every junction lane of the grid has its rule");
    assert!(junction_lanes.iter().any(|l| l.yields_to.as_ref().is_some_and(|y| !y.is_empty())), "some yield");
    assert!(done.scenarios.iter().flat_map(|s| &s.map.lanes).filter(|l| !l.is_junction).all(|l| l.yields_to.is_none()));
    let shard = work.path().join("before.shard");
    let mut before = done.scenarios.clone();
    for lane in before.iter_mut().flat_map(|s| &mut s.map.lanes) {
        lane.yields_to = None;
    }
    prospect_data::write_shard(&shard, &before).unwrap();
    prospect_data::sumo::right_of_way::add_to_shard(&shard, work.path()).expect("the build's network is found");
    assert_eq!(prospect_data::read_shard(&shard).unwrap(), done.scenarios);

    for s in &done.scenarios {
        s.validate().unwrap();
        for t in &s.tracks {
            for k in 1..t.valid.len() {
                if !(t.valid[k - 1] && t.valid[k]) {
                    continue;
                }
                let (p, q) = (t.position(k - 1), t.position(k));
                let step = ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt();
                let speed = f64::from(t.vx[k - 1]).hypot(f64::from(t.vy[k - 1]));
                assert!(
                    step <= speed * 0.15 + 1.0,
                    "{}: track {} jumps {step:.2} m at step {k}",
                    s.scenario_id,
                    t.id
                );
                // Heading follows the motion wherever the object really moves. In a turn
                // the box centre slips sideways by up to atan(L/2 · ω / v) (SUMO steers
                // the front bumper along the lane), which the tolerance allows for.
                if step > 0.5 {
                    let motion = (q[1] - p[1]).atan2(q[0] - p[0]);
                    let (h0, h1) = (f64::from(t.heading[k - 1]), f64::from(t.heading[k]));
                    let mid = h0 + wrap_angle(h1 - h0) / 2.0;
                    let omega = wrap_angle(h1 - h0).abs() / 0.1;
                    let slip = (f64::from(t.length[k]) / 2.0 * omega / (step / 0.1)).atan();
                    let err = wrap_angle(motion - mid).abs();
                    assert!(
                        err < 0.15 + slip,
                        "{}: track {} heading is {err:.2} rad off its motion at step {k} (turn slip {slip:.2})",
                        s.scenario_id,
                        t.id
                    );
                }
            }
        }
        // Every mined pair (but `following`) passes the path-conflict rule.
        if s.interaction != Some(InteractionKind::Following) {
            let [a, b] = s.pair_tracks().unwrap();
            let path = |t: &prospect_core::scenario::Track| -> Vec<Point> {
                (CURRENT_STEP..91).map(|k| t.position(k)).collect()
            };
            let (gap, _, _) = path_gap(&path(a), &path(b));
            assert!(
                gap < 1.0,
                "{}: future paths are {gap:.2} m apart",
                s.scenario_id
            );
        }
    }
}

fn simulate(net: &str, seconds: f64, seed: u64) -> prospect_data::sumo::SumoRun {
    // Relative, as a user types it: SUMO takes a config's output paths relative to the
    // config's own directory, and the signalised grid writes one more of them.
    let work = tempfile::tempdir_in(".").unwrap();
    let cwd = std::env::current_dir().unwrap();
    let relative = work.path().strip_prefix(&cwd).unwrap_or(work.path());
    assert!(relative.is_relative(), "{}", relative.display());
    let config = RunConfig {
        simulation: SimulationConfig {
            hours: seconds / 3600.0,
            seed,
            warmup_s: 90.0,
            ..Default::default()
        },
        ..Default::default()
    };
    run(
        &NetSource::parse(net).unwrap(),
        relative,
        &config,
        &|_| {},
    )
    .expect("the SUMO pipeline runs")
}

#[test]
fn signalised_grid_has_signal_states_per_via_lane_and_more_tracks_to_predict() {
    use prospect_core::geometry::point_segment;
    let done = simulate("generated:grid-tls", 420.0, 3);
    assert!(!done.scenarios.is_empty(), "no pair on the signalised grid");
    let entries = done.record.link_entries;
    eprintln!("link entries: {entries:?}");
    assert!(
        entries.total() > 100,
        "vehicles enter signalised links: {entries:?}"
    );
    assert!(
        entries.stop as f64 <= 0.005 * entries.total() as f64,
        "SUMO's drivers do not run red lights, so nearly no entry is on `stop`: {entries:?}"
    );
    let mut with_signals = 0;
    let mut states = std::collections::HashSet::new();
    let mut more_agents = 0;
    for s in &done.scenarios {
        s.validate().unwrap();
        if !s.map.traffic_lights.is_empty() {
            with_signals += 1;
            assert_eq!(s.map.traffic_lights.len(), 91);
        }
        for signal in s.map.traffic_lights.iter().flatten() {
            states.insert(signal.state);
            let lane = s.map.lanes.iter().find(|l| l.id == signal.lane_id).unwrap();
            assert!(
                lane.is_junction,
                "{}: signal on a lane outside a junction",
                s.scenario_id
            );
            let stop = signal.stop_point.expect("every state has its stop point");
            let on_lane = lane
                .points
                .windows(2)
                .any(|w| point_segment(stop, w[0], w[1]) < 0.5);
            assert!(on_lane, "{}: stop point off its lane", s.scenario_id);
        }
        assert_eq!(&s.tracks_to_predict[..2], &s.interactive_pair[..]);
        for &id in &s.tracks_to_predict {
            assert!(
                s.track(id).unwrap().valid.iter().all(|&v| v),
                "tracks to predict cover the window"
            );
        }
        more_agents += usize::from(s.tracks_to_predict.len() > 2);
    }
    assert!(with_signals > 0, "no scenario holds signal states");
    use prospect_core::scenario::SignalState;
    assert!(
        states.contains(&SignalState::Go) && states.contains(&SignalState::Stop),
        "states seen: {states:?}"
    );
    assert!(
        more_agents > 0,
        "no scenario lists more than the pair to predict"
    );
}

#[test]
fn stop_sign_grid_has_stop_signs_at_the_end_of_approach_lanes() {
    use prospect_core::geometry::distance;
    let done = simulate("generated:grid-stop", 300.0, 4);
    let with_stops: Vec<_> = done
        .scenarios
        .iter()
        .filter(|s| !s.map.stop_lines.is_empty())
        .collect();
    assert!(!with_stops.is_empty(), "no scenario with a stop sign");
    for s in with_stops {
        s.validate().unwrap();
        assert!(
            s.map.traffic_lights.is_empty(),
            "no signals on the stop-sign grid"
        );
        for stop in &s.map.stop_lines {
            let lane = s
                .map
                .lanes
                .iter()
                .find(|l| l.id == stop.lane_ids[0])
                .unwrap();
            assert!(!lane.is_junction, "stop signs control approach lanes");
            let end = *lane.points.last().unwrap();
            assert!(
                distance(end, stop.points[0]) < 0.5,
                "{}: stop sign not at the lane's end",
                s.scenario_id
            );
        }
    }
}
