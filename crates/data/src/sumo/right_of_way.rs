//! The junctions' right of way ([`Lane::yields_to`]) for scenarios cut before the
//! format carried it (version 1), read again from the SUMO network they were cut from.
//!
//! A SUMO scenario's lane ids are the indices of its network's lanes
//! ([`super::assemble::CropMap::crop`]), so each lane takes its network lane's
//! `yields_to` restricted to the lanes the scenario keeps, as a build gives it now.
//! Every lane's points are checked to lie on that network lane first: a scenario and a
//! network that do not belong together are refused, not mixed.
//!
//! [`Lane::yields_to`]: prospect_core::scenario::Lane::yields_to

use super::net::{Net, NetError};
use crate::dataset::{Dataset, DatasetError};
use crate::shard::{ShardError, read_shard, write_shard};
use prospect_core::geometry::point_segment;
use prospect_core::scenario::{Point, Scenario, SourceKind};
use std::collections::{HashMap, HashSet};
use std::io::Read;
use std::path::{Path, PathBuf};

/// How far a scenario lane's point may lie from its network lane's centerline, metres
/// (the crop keeps the network's own points; this is rounding).
pub const ON_LANE_M: f64 = 0.05;

#[derive(Debug, thiserror::Error)]
pub enum RightOfWayError {
    #[error("scenario {scenario_id}: a {kind:?} scenario has no SUMO network")]
    NotSumo { scenario_id: String, kind: SourceKind },
    #[error("scenario {scenario_id}: no seed to find its simulation by")]
    NoSeed { scenario_id: String },
    #[error(
        "scenario {scenario_id}: lane {lane} is not lane {lane} of network {network} \
         ({reason})"
    )]
    LaneMismatch {
        scenario_id: String,
        lane: i64,
        network: String,
        reason: String,
    },
    #[error(
        "{dir}: no SUMO network for this simulation (neither a .net.xml nor a \
         tls-switches.xml naming one)"
    )]
    NoNetwork { dir: PathBuf },
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Net(#[from] NetError),
    #[error(transparent)]
    Shard(#[from] ShardError),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
}

/// What adding the right of way to a set of shards did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Added {
    pub shards: usize,
    pub scenarios: usize,
    /// The scenarios' junction lanes, those given a right of way (the internal lanes of
    /// junctions that give one), and of them those that yield to a lane of their
    /// scenario.
    pub junction_lanes: usize,
    pub lanes: usize,
    pub yielding: usize,
}

/// Adds the right of way to every shard of the dataset in `dir`, reading each
/// simulation's network from `work` (the build's SUMO files, by default `dir/.work`),
/// and updates the manifest's shard sizes. Each shard is replaced whole (written
/// beside it, then renamed over it), so a failure leaves the shards as they were.
pub fn add_to_dataset(dir: &Path, work: &Path) -> Result<Added, RightOfWayError> {
    let mut dataset = Dataset::open(dir)?;
    let mut nets = Networks::new(work);
    let mut added = Added::default();
    for info in dataset.manifest.splits.values_mut() {
        for shard in &mut info.shards {
            let (bytes, more) = add_to_shard_with(&dir.join(&shard.file), &mut nets)?;
            shard.bytes = bytes;
            added.merge(&more);
        }
    }
    dataset.manifest.write(dir)?;
    Ok(added)
}

/// Adds the right of way to one shard in place, reading networks from `work`.
pub fn add_to_shard(path: &Path, work: &Path) -> Result<Added, RightOfWayError> {
    Ok(add_to_shard_with(path, &mut Networks::new(work))?.1)
}

impl Added {
    fn merge(&mut self, other: &Added) {
        self.shards += other.shards;
        self.scenarios += other.scenarios;
        self.junction_lanes += other.junction_lanes;
        self.lanes += other.lanes;
        self.yielding += other.yielding;
    }
}

/// The networks of a build's simulations, each read once.
struct Networks<'a> {
    work: &'a Path,
    read: HashMap<PathBuf, Net>,
}

impl<'a> Networks<'a> {
    fn new(work: &'a Path) -> Networks<'a> {
        Networks { work, read: HashMap::new() }
    }

    fn of(&mut self, scenario: &Scenario) -> Result<&Net, RightOfWayError> {
        if scenario.source.kind != SourceKind::Sumo {
            return Err(RightOfWayError::NotSumo {
                scenario_id: scenario.scenario_id.clone(),
                kind: scenario.source.kind,
            });
        }
        let dir = simulation_dir(self.work, scenario)?;
        if !self.read.contains_key(&dir) {
            let net = Net::read(&network_file(&dir)?)?;
            self.read.insert(dir.clone(), net);
        }
        Ok(&self.read[&dir])
    }
}

/// The shard's new size in bytes, and what was added.
fn add_to_shard_with(path: &Path, nets: &mut Networks) -> Result<(u64, Added), RightOfWayError> {
    let mut scenarios = read_shard(path)?;
    let mut added = Added { shards: 1, scenarios: scenarios.len(), ..Added::default() };
    for scenario in &mut scenarios {
        added.lanes += add_right_of_way(scenario, nets.of(scenario)?)?;
        added.junction_lanes += scenario.map.lanes.iter().filter(|l| l.is_junction).count();
        added.yielding += scenario.map.lanes.iter().filter(|l| l.yields_to.as_ref().is_some_and(|y| !y.is_empty())).count();
    }
    let mut beside = path.as_os_str().to_owned();
    beside.push(".part");
    let beside = PathBuf::from(beside);
    let bytes = write_shard(&beside, &scenarios)?;
    std::fs::rename(&beside, path).map_err(|source| RightOfWayError::Io { path: path.to_path_buf(), source })?;
    Ok((bytes, added))
}

/// The directory a build keeps one simulation's SUMO files in (`dataset sumo --work`).
pub fn simulation_dir(work: &Path, scenario: &Scenario) -> Result<PathBuf, RightOfWayError> {
    let seed = scenario.source.seed.ok_or_else(|| RightOfWayError::NoSeed {
        scenario_id: scenario.scenario_id.clone(),
    })?;
    Ok(work.join(format!("{}-s{seed}", scenario.source.network)))
}

/// The network a simulation ran on: a generated one lies beside it, a shipped one is
/// named by the header of the light switches SUMO wrote.
pub fn network_file(dir: &Path) -> Result<PathBuf, RightOfWayError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| RightOfWayError::Io { path, source }
    };
    let entries = std::fs::read_dir(dir).map_err(io(dir))?;
    let mut local: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().ends_with(".net.xml")))
        .collect();
    local.sort();
    if let Some(net) = local.into_iter().next() {
        return Ok(net);
    }
    let switches = dir.join("tls-switches.xml");
    if !switches.is_file() {
        return Err(RightOfWayError::NoNetwork { dir: dir.to_path_buf() });
    }
    let mut head = Vec::new();
    std::fs::File::open(&switches)
        .map_err(io(&switches))?
        .take(16 * 1024)
        .read_to_end(&mut head)
        .map_err(io(&switches))?;
    let head = String::from_utf8_lossy(&head);
    let key = "<net-file value=\"";
    let start = head.find(key).ok_or_else(|| RightOfWayError::NoNetwork { dir: dir.to_path_buf() })? + key.len();
    let end = head[start..].find('"').ok_or_else(|| RightOfWayError::NoNetwork { dir: dir.to_path_buf() })?;
    Ok(PathBuf::from(&head[start..start + end]))
}

/// Gives every lane of `scenario` its network lane's right of way; the count of lanes
/// that carry one.
pub fn add_right_of_way(scenario: &mut Scenario, net: &Net) -> Result<usize, RightOfWayError> {
    if scenario.source.kind != SourceKind::Sumo {
        return Err(RightOfWayError::NotSumo {
            scenario_id: scenario.scenario_id.clone(),
            kind: scenario.source.kind,
        });
    }
    let mismatch = |lane: i64, reason: String| RightOfWayError::LaneMismatch {
        scenario_id: scenario.scenario_id.clone(),
        lane,
        network: net.name.clone(),
        reason,
    };
    for lane in &scenario.map.lanes {
        let Some(own) = usize::try_from(lane.id).ok().and_then(|i| net.lanes.get(i)) else {
            return Err(mismatch(lane.id, format!("the network has {} lanes", net.lanes.len())));
        };
        if own.internal != lane.is_junction {
            return Err(mismatch(lane.id, format!("{} is {}inside a junction", own.sumo_id, if own.internal { "" } else { "not " })));
        }
        let off = lane.points.iter().map(|&p| distance_to_polyline(p, &own.shape)).fold(0.0, f64::max);
        if off > ON_LANE_M {
            return Err(mismatch(lane.id, format!("its points lie up to {off:.2} m off {}", own.sumo_id)));
        }
    }
    let kept: HashSet<i64> = scenario.map.lanes.iter().map(|l| l.id).collect();
    let mut given = 0;
    for lane in &mut scenario.map.lanes {
        lane.yields_to = net.lanes[lane.id as usize]
            .yields_to
            .as_ref()
            .map(|y| y.iter().map(|&l| l as i64).filter(|l| kept.contains(l)).collect());
        given += usize::from(lane.yields_to.is_some());
    }
    Ok(given)
}

fn distance_to_polyline(p: Point, line: &[Point]) -> f64 {
    line.windows(2).map(|w| point_segment(p, w[0], w[1])).fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sumo::assemble::{CropConfig, CropMap};
    use crate::sumo::net::{CROSSING, parse_str};
    use prospect_core::synthetic::{SyntheticConfig, junction_scenario};

    /// A scenario whose map is cut from `net` as a build cuts it.
    fn cut(net: &Net) -> Scenario {
        let mut s = junction_scenario(1, &SyntheticConfig::default());
        s.source.kind = SourceKind::Sumo;
        s.map = CropMap::new(net, CropConfig::default()).crop(&[[50.0, 0.0]], 200.0);
        s
    }

    #[test]
    fn a_scenario_cut_before_takes_what_a_build_gives_now() {
        let net = parse_str(CROSSING);
        let now = cut(&net);
        assert!(now.map.lanes.iter().any(|l| l.yields_to.as_ref().is_some_and(|y| !y.is_empty())), "the build gives it");
        let mut before = now.clone();
        for lane in &mut before.map.lanes {
            lane.yields_to = None;
        }
        assert_eq!(add_right_of_way(&mut before, &net).unwrap(), 3, "the three internal lanes");
        assert_eq!(before, now);
    }

    #[test]
    fn a_scenario_of_another_network_is_refused() {
        let net = parse_str(CROSSING);
        let mut moved = cut(&net);
        moved.map.lanes[0].points[0][1] += 1.0;
        assert!(matches!(add_right_of_way(&mut moved, &net), Err(RightOfWayError::LaneMismatch { .. })));
        let mut beyond = cut(&net);
        beyond.map.lanes[0].id = 99;
        assert!(matches!(add_right_of_way(&mut beyond, &net), Err(RightOfWayError::LaneMismatch { .. })));
        let mut flipped = cut(&net);
        flipped.map.lanes[0].is_junction = !flipped.map.lanes[0].is_junction;
        assert!(matches!(add_right_of_way(&mut flipped, &net), Err(RightOfWayError::LaneMismatch { .. })));
        let mut womd = cut(&net);
        womd.source.kind = SourceKind::Womd;
        assert!(matches!(add_right_of_way(&mut womd, &net), Err(RightOfWayError::NotSumo { .. })));
    }

    #[test]
    fn the_network_of_a_simulation_is_found_beside_it_or_by_its_switches() {
        let work = tempfile::tempdir().unwrap();
        let generated = work.path().join("grid-s3");
        std::fs::create_dir(&generated).unwrap();
        std::fs::write(generated.join("grid.net.xml"), CROSSING).unwrap();
        assert_eq!(network_file(&generated).unwrap(), generated.join("grid.net.xml"));
        let shipped = work.path().join("berlin-s1");
        std::fs::create_dir(&shipped).unwrap();
        std::fs::write(
            shipped.join("tls-switches.xml"),
            "<!-- <input>\n<net-file value=\"/somewhere/berlin.net.xml.gz\"/>\n</input> -->\n<tlsStates/>",
        )
        .unwrap();
        assert_eq!(network_file(&shipped).unwrap(), PathBuf::from("/somewhere/berlin.net.xml.gz"));
        let empty = work.path().join("none-s1");
        std::fs::create_dir(&empty).unwrap();
        assert!(matches!(network_file(&empty), Err(RightOfWayError::NoNetwork { .. })));
    }
}

