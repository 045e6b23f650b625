//! Traffic-light states from SUMO, and the signals and stop signs of a scenario's map.
//!
//! SUMO writes a light's state string at time 0 and at every switch (`SaveTLSSwitchStates`);
//! a state holds until the next switch. Character `i` of a light's state is the link with
//! that `tl` and `linkIndex` in the net; the lane a state belongs to is that link's `via`
//! lane (the junction-internal lane of the movement), its stop point the via lane's first
//! point. The mapping of SUMO's characters onto WOMD's states is in docs/data.md.

use super::net::Net;
use prospect_core::scenario::SignalState;
use quick_xml::events::Event;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum SignalError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: XML error at byte {position}: {message}")]
    Xml {
        path: PathBuf,
        position: u64,
        message: String,
    },
    #[error("{path}: tlsState {field} {value:?} is not valid")]
    BadState {
        path: PathBuf,
        field: &'static str,
        value: String,
    },
}

/// The additional file that makes SUMO write every switch of every light to `dest`.
pub fn switch_states_xml(dest: &Path) -> String {
    format!(
        "<additional>\n  <timedEvent type=\"SaveTLSSwitchStates\" dest=\"{}\"/>\n</additional>\n",
        dest.display()
    )
}

/// SUMO's link character → WOMD's lane state. `None`: no signal (`O`, off).
///
/// `g` (green, must yield) is `go`: WOMD has no permissive green, and the movement may
/// go. No arrow states: each via lane is one movement, so the plain state already says
/// what that movement may do.
pub fn womd_state(c: u8) -> Option<SignalState> {
    Some(match c {
        b'G' | b'g' => SignalState::Go,
        b'y' => SignalState::Caution,
        b'r' | b'u' => SignalState::Stop,
        b's' => SignalState::FlashingStop,
        b'o' => SignalState::FlashingCaution,
        b'O' => return None,
        _ => SignalState::Unknown,
    })
}

/// Every light's switches: `(time s, state string)` in time order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SignalPlan {
    lights: HashMap<String, Vec<(f64, Vec<u8>)>>,
}

impl SignalPlan {
    /// Reads SUMO's `SaveTLSSwitchStates` output.
    pub fn read(path: &Path) -> Result<SignalPlan, SignalError> {
        let text = std::fs::read(path).map_err(|source| SignalError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    fn parse(text: &[u8], path: &Path) -> Result<SignalPlan, SignalError> {
        let mut xml = quick_xml::Reader::from_reader(text);
        let mut plan = SignalPlan::default();
        let bad = |field, value: &str| SignalError::BadState {
            path: path.to_path_buf(),
            field,
            value: value.chars().take(80).collect(),
        };
        loop {
            let event = xml.read_event().map_err(|e| SignalError::Xml {
                path: path.to_path_buf(),
                position: xml.buffer_position(),
                message: e.to_string(),
            })?;
            match event {
                Event::Start(e) | Event::Empty(e) if e.name().as_ref() == b"tlsState" => {
                    let get = |key: &[u8]| {
                        e.attributes()
                            .flatten()
                            .find(|a| a.key.as_ref() == key)
                            .map(|a| String::from_utf8_lossy(&a.value).into_owned())
                            .unwrap_or_default()
                    };
                    let time_text = get(b"time");
                    let time: f64 = time_text
                        .parse()
                        .ok()
                        .filter(|t: &f64| t.is_finite())
                        .ok_or_else(|| bad("time", &time_text))?;
                    let state = get(b"state");
                    if !state.is_ascii() {
                        return Err(bad("state", &state));
                    }
                    plan.lights
                        .entry(get(b"id"))
                        .or_default()
                        .push((time, state.into_bytes()));
                }
                Event::Eof => break,
                _ => {}
            }
        }
        for switches in plan.lights.values_mut() {
            switches.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        Ok(plan)
    }

    /// The character of link `index` of light `tl` at `time`: the last switch at or
    /// before it (none before the first).
    pub fn link_state(&self, tl: &str, index: usize, time: f64) -> Option<u8> {
        let switches = self.lights.get(tl)?;
        let after = switches.partition_point(|s| s.0 <= time + 1e-6);
        switches[after.checked_sub(1)?].1.get(index).copied()
    }

    pub fn is_empty(&self) -> bool {
        self.lights.is_empty()
    }
}

/// How vehicles entered signalised links: a count per state of the link at the step a
/// vehicle moves from an incoming lane onto the link's via lane.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkEntries {
    pub go: u64,
    pub caution: u64,
    pub stop: u64,
    /// Flashing, off or unknown states.
    pub other: u64,
}

impl LinkEntries {
    pub fn add(&mut self, state: Option<SignalState>) {
        match state {
            Some(SignalState::Go | SignalState::ArrowGo) => self.go += 1,
            Some(SignalState::Caution | SignalState::ArrowCaution) => self.caution += 1,
            Some(SignalState::Stop | SignalState::ArrowStop) => self.stop += 1,
            _ => self.other += 1,
        }
    }

    pub fn merge(&mut self, other: &LinkEntries) {
        self.go += other.go;
        self.caution += other.caution;
        self.stop += other.stop;
        self.other += other.other;
    }

    pub fn total(&self) -> u64 {
        self.go + self.caution + self.stop + self.other
    }
}

/// The signalised links of a net, by (incoming lane, via lane).
pub struct SignalLinks<'a> {
    net: &'a Net,
    plan: &'a SignalPlan,
    by_lanes: HashMap<(usize, usize), usize>,
}

impl<'a> SignalLinks<'a> {
    pub fn new(net: &'a Net, plan: &'a SignalPlan) -> SignalLinks<'a> {
        let by_lanes = net
            .links
            .iter()
            .enumerate()
            .filter(|(_, l)| l.signal.is_some())
            .map(|(i, l)| ((l.from, l.via), i))
            .collect();
        SignalLinks {
            net,
            plan,
            by_lanes,
        }
    }

    /// The state of the link from lane `from` onto via lane `via` at `time`, if the
    /// link is signalised. `Some(None)`: signalised, but the light is off.
    pub fn state(&self, from: usize, via: usize, time: f64) -> Option<Option<SignalState>> {
        let link = &self.net.links[*self.by_lanes.get(&(from, via))?];
        let (tl, index) = link.signal.as_ref()?;
        Some(self.plan.link_state(tl, *index, time).and_then(womd_state))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SWITCHES: &str = r#"<tlsStates>
    <tlsState time="0.00" id="A1" programID="0" phase="0" state="Gr"/>
    <tlsState time="30.00" id="A1" programID="0" phase="1" state="yr"/>
    <tlsState time="33.00" id="A1" programID="0" phase="2" state="rG"/>
    <tlsState time="0.00" id="B" programID="0" phase="0" state="O"/>
</tlsStates>"#;

    #[test]
    fn states_hold_until_the_next_switch() {
        let plan = SignalPlan::parse(SWITCHES.as_bytes(), Path::new("tls.xml")).unwrap();
        assert_eq!(plan.link_state("A1", 0, 0.0), Some(b'G'));
        assert_eq!(plan.link_state("A1", 0, 29.9), Some(b'G'));
        assert_eq!(
            plan.link_state("A1", 0, 30.0),
            Some(b'y'),
            "a switch applies at its time"
        );
        assert_eq!(plan.link_state("A1", 1, 32.9), Some(b'r'));
        assert_eq!(plan.link_state("A1", 1, 500.0), Some(b'G'));
        assert_eq!(plan.link_state("A1", 2, 10.0), None, "no such link");
        assert_eq!(plan.link_state("C", 0, 10.0), None, "no such light");
        assert_eq!(
            plan.link_state("A1", 0, -1.0),
            None,
            "before the first state"
        );
        assert_eq!(
            plan.link_state("B", 0, 1.0).and_then(womd_state),
            None,
            "off is no signal"
        );
    }

    #[test]
    fn mapping_onto_womd_states() {
        let map = |s: &str| s.bytes().map(womd_state).collect::<Vec<_>>();
        use SignalState::*;
        assert_eq!(
            map("GgyrusoO"),
            [
                Some(Go),
                Some(Go),
                Some(Caution),
                Some(Stop),
                Some(Stop),
                Some(FlashingStop),
                Some(FlashingCaution),
                None
            ]
        );
    }

    #[test]
    fn bad_files_are_typed_errors() {
        let bad = SignalPlan::parse(
            br#"<tlsStates><tlsState time="x" id="A" state="G"/></tlsStates>"#,
            Path::new("t"),
        );
        assert!(
            matches!(bad, Err(SignalError::BadState { field: "time", .. })),
            "{bad:?}"
        );
        let bad = SignalPlan::parse(b"<tlsStates><tlsState", Path::new("t"));
        assert!(matches!(bad, Err(SignalError::Xml { .. })), "{bad:?}");
    }
}
