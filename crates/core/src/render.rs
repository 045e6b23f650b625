//! SVG pictures of a scenario, in the look of the paper's figures: lanes light grey,
//! agents as oriented boxes, history solid, ground-truth future dashed, agent A green,
//! agent B violet, other vehicles gold, ★ at final positions, the legend top-left.
//!
//! Pure string building, so the CLI (which rasterises to PNG) and the browser (through
//! the wasm binding) draw the very same picture.

use crate::geometry::{Frame, box_corners, distance};
use crate::metrics::eval::PredictionRecord;
use crate::scenario::{
    CURRENT_STEP, ObjectType, Point, Scenario, ScenarioError, SignalState, Track,
};
use std::fmt::Write;

pub const COLOR_AGENT_A: &str = "#2ca02c";
pub const COLOR_AGENT_B: &str = "#8e44ad";
pub const COLOR_OTHER: &str = "#d4a017";
pub const COLOR_LANE: &str = "#cfcfcf";
pub const COLOR_ROAD_EDGE: &str = "#8a8a8a";
pub const COLOR_STOP_SIGN: &str = "#b03a2e";

/// The colour a signal state is drawn in, and whether it is flashing (drawn dashed).
pub fn signal_style(state: SignalState) -> (&'static str, bool) {
    match state {
        SignalState::Go | SignalState::ArrowGo => ("#1e9e4a", false),
        SignalState::Caution | SignalState::ArrowCaution => ("#f0a800", false),
        SignalState::Stop | SignalState::ArrowStop => ("#d62718", false),
        SignalState::FlashingStop => ("#d62718", true),
        SignalState::FlashingCaution => ("#f0a800", true),
        SignalState::Unknown => ("#7f7f7f", false),
    }
}

/// The first `length` metres of a polyline.
fn head_of(points: &[Point], length: f64) -> Vec<Point> {
    let mut out = vec![points[0]];
    let mut left = length;
    for w in points.windows(2) {
        let d = distance(w[0], w[1]);
        if d >= left {
            let t = left / d.max(1e-9);
            out.push([
                w[0][0] + t * (w[1][0] - w[0][0]),
                w[0][1] + t * (w[1][1] - w[0][1]),
            ]);
            break;
        }
        out.push(w[1]);
        left -= d;
    }
    out
}

/// Signal states at the current step: the first metres of each controlled lane in the
/// state's colour (dashed when flashing), a dot on its stop point.
fn draw_signals(svg: &mut String, view: &Viewport, scenario: &Scenario, lane_px: f64) {
    let Some(signals) = scenario.map.traffic_lights.get(CURRENT_STEP) else {
        return;
    };
    for signal in signals {
        let Some(lane) = scenario.map.lanes.iter().find(|l| l.id == signal.lane_id) else {
            continue;
        };
        if lane.points.is_empty() || !lane.points.iter().any(|&p| view.contains(p, 10.0)) {
            continue;
        }
        let (color, flashing) = signal_style(signal.state);
        let dash = if flashing {
            r#" stroke-dasharray="3 2""#
        } else {
            ""
        };
        let _ = write!(
            svg,
            r#"<path class="signal" d="{}" stroke="{color}" stroke-width="{:.2}" stroke-opacity="0.85"{dash}/>"#,
            view.path(head_of(&lane.points, 6.0)),
            lane_px * 2.2
        );
        let stop = signal.stop_point.unwrap_or(lane.points[0]);
        let (x, y) = view.px(stop);
        let _ = write!(
            svg,
            r##"<circle cx="{x:.1}" cy="{y:.1}" r="{:.1}" fill="{color}" stroke="#333" stroke-width="0.6"/>"##,
            (lane_px * 1.6).max(2.5)
        );
    }
}

/// Stop signs (stop lines of one point): small red octagons.
fn draw_stop_signs(svg: &mut String, view: &Viewport, scenario: &Scenario) {
    for stop in scenario
        .map
        .stop_lines
        .iter()
        .filter(|s| s.points.len() == 1)
    {
        if !view.contains(stop.points[0], 5.0) {
            continue;
        }
        let (x, y) = view.px(stop.points[0]);
        octagon(svg, "stop-sign", x, y, 7.0);
    }
}
pub const FONT_FAMILY: &str = "DejaVu Sans, Verdana, sans-serif";

/// Which frame the picture is drawn in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ViewFrame {
    /// Agent A's frame at the current step, A heading to the right (as in the paper).
    #[default]
    AgentA,
    /// World axes (east right, north up), centred on the pair.
    World,
}

#[derive(Debug, Clone)]
pub struct RenderOptions {
    pub frame: ViewFrame,
    /// Picture size in pixels.
    pub width: u32,
    pub height: u32,
    /// Metres of context kept around the pair's trajectories.
    pub margin_m: f64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            frame: ViewFrame::AgentA,
            width: 960,
            height: 720,
            margin_m: 18.0,
        }
    }
}

/// Maps frame coordinates (metres, y up) to pixels (y down).
struct Viewport {
    frame: Frame,
    min: Point,
    max: Point,
    scale: f64,
}

impl Viewport {
    fn px(&self, world: Point) -> (f64, f64) {
        let p = self.frame.to_local(world);
        (
            (p[0] - self.min[0]) * self.scale,
            (self.max[1] - p[1]) * self.scale,
        )
    }

    fn contains(&self, world: Point, slack: f64) -> bool {
        let p = self.frame.to_local(world);
        p[0] >= self.min[0] - slack
            && p[0] <= self.max[0] + slack
            && p[1] >= self.min[1] - slack
            && p[1] <= self.max[1] + slack
    }

    fn path(&self, points: impl IntoIterator<Item = Point>) -> String {
        let mut d = String::new();
        for (i, p) in points.into_iter().enumerate() {
            let (x, y) = self.px(p);
            let _ = write!(d, "{}{:.1},{:.1}", if i == 0 { "M" } else { " L" }, x, y);
        }
        d
    }
}

/// Draws `scenario` as a standalone SVG document.
pub fn render_svg(scenario: &Scenario, options: &RenderOptions) -> Result<String, ScenarioError> {
    render_panel(scenario, options, None)
}

/// Panels side by side, one per `(title, predictions)`: the same scene, each with its
/// method's K predicted pairs drawn over it (the best pair boldest).
pub fn render_predictions_svg(
    scenario: &Scenario,
    options: &RenderOptions,
    panels: &[(&str, &PredictionRecord)],
) -> Result<String, ScenarioError> {
    let (w, h) = (options.width, options.height);
    let total = w * panels.len().max(1) as u32;
    let mut svg = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{total}" height="{h}" viewBox="0 0 {total} {h}" font-family="{FONT_FAMILY}">"#
    );
    for (i, (title, record)) in panels.iter().enumerate() {
        let panel = render_panel(scenario, options, Some((title, record)))?;
        let _ = write!(
            svg,
            r#"<g transform="translate({},0)">{panel}</g>"#,
            i as u32 * w
        );
    }
    svg.push_str("</svg>");
    Ok(svg)
}

fn render_panel(
    scenario: &Scenario,
    options: &RenderOptions,
    predictions: Option<(&str, &PredictionRecord)>,
) -> Result<String, ScenarioError> {
    let [a, b] = scenario.pair_tracks()?;
    let frame = match options.frame {
        ViewFrame::AgentA => Frame::of_track(a, CURRENT_STEP),
        ViewFrame::World => Frame::new(a.position(CURRENT_STEP), 0.0),
    };
    let view = fit(frame, &[a, b], options);
    let (w, h) = (options.width, options.height);
    let mut svg = String::with_capacity(64 * 1024);
    let _ = write!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="{FONT_FAMILY}">"#
    );
    let _ = write!(svg, r#"<rect width="{w}" height="{h}" fill="white"/>"#);

    // Map: lanes, road edges, stop lines, clipped to what is in view.
    let lane_px = (0.35 * view.scale).clamp(1.0, 2.5);
    svg.push_str(r#"<g fill="none" stroke-linecap="round" stroke-linejoin="round">"#);
    for lane in &scenario.map.lanes {
        if lane.points.iter().any(|&p| view.contains(p, 10.0)) {
            let _ = write!(
                svg,
                r#"<path d="{}" stroke="{COLOR_LANE}" stroke-width="{lane_px:.2}"/>"#,
                view.path(lane.points.iter().copied())
            );
        }
    }
    for edge in &scenario.map.road_edges {
        if edge.points.iter().any(|&p| view.contains(p, 10.0)) {
            let _ = write!(
                svg,
                r#"<path d="{}" stroke="{COLOR_ROAD_EDGE}" stroke-width="{:.2}"/>"#,
                view.path(edge.points.iter().copied()),
                lane_px * 0.8
            );
        }
    }
    for stop in scenario
        .map
        .stop_lines
        .iter()
        .filter(|s| s.points.len() > 1)
    {
        if stop.points.iter().any(|&p| view.contains(p, 10.0)) {
            let _ = write!(
                svg,
                r##"<path d="{}" stroke="{COLOR_STOP_SIGN}" stroke-width="{:.2}"/>"##,
                view.path(stop.points.iter().copied()),
                lane_px * 1.2
            );
        }
    }
    draw_signals(&mut svg, &view, scenario, lane_px);
    svg.push_str("</g>");
    draw_stop_signs(&mut svg, &view, scenario);

    // Other objects first, so the pair is drawn on top.
    let pair = scenario.interactive_pair;
    for track in scenario.tracks.iter().filter(|t| !pair.contains(&t.id)) {
        if track.is_valid_at(CURRENT_STEP) && view.contains(track.position(CURRENT_STEP), 5.0) {
            draw_track(
                &mut svg,
                &view,
                track,
                COLOR_OTHER,
                scenario.has_future,
                1.5,
                false,
            );
        }
    }
    if let Some((_, record)) = predictions {
        draw_predictions(&mut svg, &view, [a, b], record);
    }
    draw_track(
        &mut svg,
        &view,
        b,
        COLOR_AGENT_B,
        scenario.has_future,
        2.6,
        true,
    );
    draw_track(
        &mut svg,
        &view,
        a,
        COLOR_AGENT_A,
        scenario.has_future,
        2.6,
        true,
    );

    draw_legend(&mut svg, scenario.has_future, predictions.is_some(), Controls::of(scenario));
    if let Some((title, record)) = predictions {
        let _ = write!(
            svg,
            r##"<text x="{}" y="28" font-size="18" font-weight="bold" fill="#222" text-anchor="end">{} ({} pairs)</text>"##,
            w - 14,
            xml_escape(title),
            record.pairs.len()
        );
    }
    draw_scale_bar(&mut svg, &view, w, h);
    let _ = write!(
        svg,
        r##"<text x="12" y="{}" font-size="13" fill="#555">{}</text>"##,
        h - 12,
        xml_escape(&scenario.scenario_id)
    );
    svg.push_str("</svg>");
    Ok(svg)
}

/// Frames the pair's whole trajectories plus a margin, at the picture's aspect ratio.
fn fit(frame: Frame, tracks: &[&Track], options: &RenderOptions) -> Viewport {
    let mut min = [f64::INFINITY; 2];
    let mut max = [f64::NEG_INFINITY; 2];
    for track in tracks {
        for step in (0..track.valid.len()).filter(|&s| track.valid[s]) {
            let p = frame.to_local(track.position(step));
            for i in 0..2 {
                min[i] = min[i].min(p[i]);
                max[i] = max[i].max(p[i]);
            }
        }
    }
    let m = options.margin_m;
    let (mut min, mut max) = ([min[0] - m, min[1] - m], [max[0] + m, max[1] + m]);
    let (w, h) = (f64::from(options.width), f64::from(options.height));
    // At least 40 m across; then widen the short side to the picture's aspect.
    let span = [(max[0] - min[0]).max(40.0), (max[1] - min[1]).max(40.0)];
    let scale = (w / span[0]).min(h / span[1]);
    let extra = [
        (w / scale - (max[0] - min[0])) / 2.0,
        (h / scale - (max[1] - min[1])) / 2.0,
    ];
    for i in 0..2 {
        min[i] -= extra[i];
        max[i] += extra[i];
    }
    Viewport {
        frame,
        min,
        max,
        scale,
    }
}

fn draw_track(
    svg: &mut String,
    view: &Viewport,
    track: &Track,
    color: &str,
    has_future: bool,
    width: f64,
    agent: bool,
) {
    let steps = track.valid.len();
    let history: Vec<Point> = (0..=CURRENT_STEP.min(steps - 1))
        .filter(|&s| track.valid[s])
        .map(|s| track.position(s))
        .collect();
    let future: Vec<Point> = if has_future {
        (CURRENT_STEP..steps)
            .filter(|&s| track.valid[s])
            .map(|s| track.position(s))
            .collect()
    } else {
        Vec::new()
    };
    if future.len() > 1 {
        let _ = write!(
            svg,
            r#"<path d="{}" fill="none" stroke="{color}" stroke-width="{width}" stroke-dasharray="{} {}" stroke-linecap="round" opacity="{}"/>"#,
            view.path(future.iter().copied()),
            width * 2.6,
            width * 1.6,
            if agent { 1.0 } else { 0.7 }
        );
    }
    if history.len() > 1 {
        let _ = write!(
            svg,
            r#"<path d="{}" fill="none" stroke="{color}" stroke-width="{width}" stroke-linecap="round"/>"#,
            view.path(history.iter().copied())
        );
    }
    if track.is_valid_at(CURRENT_STEP) {
        let heading = f64::from(track.heading[CURRENT_STEP]);
        let (len, wid) = (
            f64::from(track.length[CURRENT_STEP]),
            f64::from(track.width[CURRENT_STEP]),
        );
        let corners = box_corners(track.position(CURRENT_STEP), heading, len, wid);
        let pts: Vec<String> = corners
            .iter()
            .map(|&c| view.px(c))
            .map(|(x, y)| format!("{x:.1},{y:.1}"))
            .collect();
        let (fill_opacity, stroke) = if agent { (0.55, 1.6) } else { (0.35, 1.0) };
        let _ = write!(
            svg,
            r#"<polygon points="{}" fill="{color}" fill-opacity="{fill_opacity}" stroke="{color}" stroke-width="{stroke}"/>"#,
            pts.join(" ")
        );
        if track.object_type == ObjectType::Pedestrian {
            return;
        }
        // A short tick at the front edge shows which way the box faces.
        let (f0, f1) = (view.px(corners[0]), view.px(corners[3]));
        let _ = write!(
            svg,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#333" stroke-width="1.4"/>"##,
            f0.0, f0.1, f1.0, f1.1
        );
    }
    if agent {
        if let Some(&last) = future.last() {
            let (x, y) = view.px(last);
            star(svg, x, y, 9.0, color);
        }
    }
}

/// A five-pointed star centred at (x, y).
fn star(svg: &mut String, x: f64, y: f64, r: f64, color: &str) {
    let mut pts = String::new();
    for k in 0..10 {
        let radius = if k % 2 == 0 { r } else { r * 0.45 };
        let a = -std::f64::consts::FRAC_PI_2 + k as f64 * std::f64::consts::PI / 5.0;
        let _ = write!(
            pts,
            "{:.1},{:.1} ",
            x + radius * a.cos(),
            y + radius * a.sin()
        );
    }
    let _ = write!(
        svg,
        r#"<polygon points="{}" fill="{color}" stroke="black" stroke-width="0.8"/>"#,
        pts.trim_end()
    );
}

/// The K predicted pairs, from each agent's current position; the best pair boldest.
fn draw_predictions(
    svg: &mut String,
    view: &Viewport,
    agents: [&Track; 2],
    record: &PredictionRecord,
) {
    let best = record
        .pairs
        .iter()
        .map(|p| p.score)
        .fold(f64::MIN_POSITIVE, f64::max);
    let mut order: Vec<usize> = (0..record.pairs.len()).collect();
    order.sort_by(|&i, &j| record.pairs[i].score.total_cmp(&record.pairs[j].score));
    for k in order {
        let pair = &record.pairs[k];
        let strength = (pair.score / best).clamp(0.0, 1.0);
        for (x, color) in [COLOR_AGENT_A, COLOR_AGENT_B].into_iter().enumerate() {
            let trajectory = &pair.trajectories[x];
            let points =
                std::iter::once(agents[x].position(CURRENT_STEP)).chain(trajectory.iter().copied());
            let _ = write!(
                svg,
                r#"<path d="{}" fill="none" stroke="{color}" stroke-width="{:.2}" opacity="{:.2}" stroke-linecap="round"/>"#,
                view.path(points),
                1.2 + 1.8 * strength,
                0.3 + 0.6 * strength
            );
            if let Some(&end) = trajectory.last() {
                let (x, y) = view.px(end);
                let _ = write!(
                    svg,
                    r#"<circle cx="{x:.1}" cy="{y:.1}" r="3.2" fill="{color}" opacity="{:.2}"/>"#,
                    0.4 + 0.6 * strength
                );
            }
        }
    }
}

fn draw_legend(svg: &mut String, has_future: bool, predictions: bool, controls: Controls) {
    let mut rows: Vec<(&str, &str, bool)> = vec![("Agent A history", COLOR_AGENT_A, false)];
    if has_future {
        rows.push(("Agent A ground truth", COLOR_AGENT_A, true));
    }
    rows.push(("Agent B history", COLOR_AGENT_B, false));
    if has_future {
        rows.push(("Agent B ground truth", COLOR_AGENT_B, true));
    }
    if predictions {
        rows.push(("Predicted (A, B) pairs", "#555", false));
    }
    rows.push(("Other objects", COLOR_OTHER, false));
    let row_h = 22.0;
    let extra = usize::from(has_future) + 1 + usize::from(controls.signals) + usize::from(controls.stop_signs);
    let height = row_h * (rows.len() + extra) as f64 + 10.0;
    let _ = write!(
        svg,
        r##"<rect x="10" y="10" width="212" height="{height:.0}" rx="4" fill="white" fill-opacity="0.92" stroke="#999"/>"##
    );
    let mut y = 10.0 + row_h;
    for (label, color, dashed) in rows {
        let dash = if dashed {
            r#" stroke-dasharray="7 4""#
        } else {
            ""
        };
        let _ = write!(
            svg,
            r##"<line x1="22" y1="{:.1}" x2="58" y2="{:.1}" stroke="{color}" stroke-width="2.6"{dash}/><text x="68" y="{:.1}" font-size="14" fill="#222">{label}</text>"##,
            y - 5.0,
            y - 5.0,
            y
        );
        y += row_h;
    }
    if has_future {
        star(svg, 40.0, y - 5.0, 8.0, "#777");
        let _ = write!(
            svg,
            r##"<text x="68" y="{y:.1}" font-size="14" fill="#222">Final position</text>"##
        );
        y += row_h;
    }
    let _ = write!(
        svg,
        r##"<line x1="22" y1="{:.1}" x2="58" y2="{:.1}" stroke="{COLOR_LANE}" stroke-width="2.5"/><text x="68" y="{y:.1}" font-size="14" fill="#222">Lane centerlines</text>"##,
        y - 5.0,
        y - 5.0
    );
    y += row_h;
    if controls.signals {
        for (i, state) in [SignalState::Go, SignalState::Caution, SignalState::Stop].into_iter().enumerate() {
            let x = 22.0 + 12.0 * i as f64;
            let _ = write!(
                svg,
                r##"<line x1="{x:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-width="5"/>"##,
                y - 5.0,
                x + 10.0,
                y - 5.0,
                signal_style(state).0
            );
        }
        let _ = write!(
            svg,
            r##"<text x="68" y="{y:.1}" font-size="14" fill="#222">Signal go / caution / stop</text>"##
        );
        y += row_h;
    }
    if controls.stop_signs {
        octagon(svg, "legend", 40.0, y - 5.0, 7.0);
        let _ = write!(
            svg,
            r##"<text x="68" y="{y:.1}" font-size="14" fill="#222">Stop sign</text>"##
        );
    }
}

/// Which traffic controls a picture shows (their legend rows).
#[derive(Debug, Clone, Copy, Default)]
struct Controls {
    signals: bool,
    stop_signs: bool,
}

impl Controls {
    fn of(scenario: &Scenario) -> Controls {
        Controls {
            signals: scenario
                .map
                .traffic_lights
                .get(CURRENT_STEP)
                .is_some_and(|s| !s.is_empty()),
            stop_signs: scenario.map.stop_lines.iter().any(|s| s.points.len() == 1),
        }
    }
}

/// A stop sign: a red octagon centred on (x, y) pixels.
fn octagon(svg: &mut String, class: &str, x: f64, y: f64, r: f64) {
    let corners: Vec<String> = (0..8)
        .map(|i| {
            let a = std::f64::consts::PI / 8.0 * (2 * i + 1) as f64;
            format!("{:.1},{:.1}", x + r * a.cos(), y + r * a.sin())
        })
        .collect();
    let _ = write!(
        svg,
        r#"<polygon class="{class}" points="{}" fill="{COLOR_STOP_SIGN}" stroke="white" stroke-width="0.8"/>"#,
        corners.join(" ")
    );
}

fn draw_scale_bar(svg: &mut String, view: &Viewport, w: u32, h: u32) {
    let metres = [5.0, 10.0, 20.0, 50.0, 100.0]
        .into_iter()
        .find(|m| m * view.scale >= 60.0)
        .unwrap_or(100.0);
    let len = metres * view.scale;
    let (x1, y) = (f64::from(w) - 16.0, f64::from(h) - 18.0);
    let x0 = x1 - len;
    let _ = write!(
        svg,
        r##"<path d="M{x0:.1},{:.1} V{y:.1} H{x1:.1} V{:.1}" fill="none" stroke="#444" stroke-width="1.5"/><text x="{:.1}" y="{:.1}" font-size="13" fill="#444" text-anchor="middle">{metres} m</text>"##,
        y - 5.0,
        y - 5.0,
        (x0 + x1) / 2.0,
        y - 8.0
    );
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{SyntheticConfig, junction_scenario};

    #[test]
    fn draws_both_agents_legend_and_lanes() {
        let s = junction_scenario(3, &SyntheticConfig::default());
        let svg = render_svg(&s, &RenderOptions::default()).unwrap();
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>"));
        assert!(svg.contains(COLOR_AGENT_A) && svg.contains(COLOR_AGENT_B));
        assert!(svg.contains("Agent A ground truth") && svg.contains("stroke-dasharray"));
        assert!(svg.matches(COLOR_LANE).count() > 5, "lanes are drawn");
    }

    #[test]
    fn prediction_panels_draw_every_pair_side_by_side() {
        use crate::metrics::eval::constant_velocity;
        let s = junction_scenario(3, &SyntheticConfig::default());
        let record = constant_velocity(&s).unwrap();
        let options = RenderOptions::default();
        let svg = render_predictions_svg(&s, &options, &[("first", &record), ("second", &record)])
            .unwrap();
        assert!(svg.contains(&format!("width=\"{}\"", 2 * options.width)));
        assert!(svg.contains("first (1 pairs)") && svg.contains("second (1 pairs)"));
        assert!(svg.contains("Predicted (A, B) pairs"));
        // One circle per agent per pair per panel.
        assert_eq!(svg.matches("<circle").count(), 4);
    }

    #[test]
    fn signal_states_at_the_current_step_and_stop_signs_are_drawn() {
        use crate::scenario::{LaneSignal, StopLine};
        let mut s = junction_scenario(3, &SyntheticConfig::default());
        // The lane nearest agent A, so that it is in view.
        let a = s.pair_tracks().unwrap()[0].position(CURRENT_STEP);
        let near = |l: &&crate::scenario::Lane| {
            l.points
                .iter()
                .map(|&p| distance(p, a))
                .fold(f64::INFINITY, f64::min)
        };
        let lane = s
            .map
            .lanes
            .iter()
            .min_by(|x, y| near(x).total_cmp(&near(y)))
            .unwrap()
            .clone();
        let steps = s.tracks[0].valid.len();
        // Stop now, go later: the picture shows the current step's state.
        s.map.traffic_lights = (0..steps)
            .map(|k| {
                let state = if k <= CURRENT_STEP {
                    SignalState::Stop
                } else {
                    SignalState::Go
                };
                vec![LaneSignal {
                    lane_id: lane.id,
                    state,
                    stop_point: Some(lane.points[0]),
                }]
            })
            .collect();
        let sign = *lane
            .points
            .iter()
            .min_by(|p, q| distance(**p, a).total_cmp(&distance(**q, a)))
            .unwrap();
        s.map.stop_lines.push(StopLine {
            id: 9999,
            lane_ids: vec![lane.id],
            points: vec![sign],
        });
        s.validate().unwrap();
        let options = RenderOptions {
            frame: ViewFrame::World,
            ..RenderOptions::default()
        };
        let svg = render_svg(&s, &options).unwrap();
        let (stop, _) = signal_style(SignalState::Stop);
        let (go, _) = signal_style(SignalState::Go);
        assert_eq!(svg.matches(r#"class="signal""#).count(), 1);
        let at = svg.find(r#"class="signal""#).unwrap();
        let element = &svg[at..at + svg[at..].find("/>").unwrap()];
        assert!(element.contains(&format!(r#"stroke="{stop}""#)) && !element.contains(go), "{element}");
        assert!(svg.contains("Signal go / caution / stop") && svg.contains("Stop sign"), "legend rows");
        assert_eq!(svg.matches(r#"class="stop-sign""#).count(), 1);
    }

    #[test]
    fn agent_a_faces_right_in_its_frame() {
        let s = junction_scenario(11, &SyntheticConfig::default());
        let a = s.track(1).unwrap();
        let view = fit(
            Frame::of_track(a, CURRENT_STEP),
            &[a],
            &RenderOptions::default(),
        );
        let now = view.px(a.position(CURRENT_STEP));
        let before = view.px(a.position(CURRENT_STEP - 5));
        assert!(now.0 > before.0, "A moves to the right");
        assert!((now.1 - before.1).abs() < 0.2 * (now.0 - before.0).abs() + 1.0);
    }

    #[test]
    fn without_future_there_is_no_ground_truth() {
        let mut s = junction_scenario(5, &SyntheticConfig::default());
        s.has_future = false;
        let svg = render_svg(&s, &RenderOptions::default()).unwrap();
        assert!(!svg.contains("ground truth"));
    }
}
