//! Reading SUMO road networks (`.net.xml`, optionally gzipped) into lanes with topology.
//!
//! Every drivable lane becomes a centerline polyline; junction-internal lanes (`:J_i_k`,
//! which carry vehicles across junctions) are kept and flagged, and connections become
//! successor/predecessor links (`from → via → to`). Coordinates are shifted back by the
//! net's `netOffset`, so OSM-derived nets come out in their UTM coordinates.

use prospect_core::scenario::{LaneType, Point};
use quick_xml::events::{BytesStart, Event};
use std::collections::HashMap;
use std::io::BufRead;
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum NetError {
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
    #[error("{path}: lane {lane}: bad `{attribute}` value {value:?}")]
    BadAttribute {
        path: PathBuf,
        lane: String,
        attribute: &'static str,
        value: String,
    },
    #[error("{path}: no drivable lanes (is this a SUMO .net.xml?)")]
    NoLanes { path: PathBuf },
}

/// One SUMO lane.
#[derive(Debug, Clone, PartialEq)]
pub struct NetLane {
    /// SUMO's lane id, e.g. `A0B0_1` or `:B1_3_0`.
    pub sumo_id: String,
    pub edge: String,
    /// 0 = rightmost lane of its edge.
    pub index: usize,
    pub internal: bool,
    pub lane_type: LaneType,
    pub speed: f32,
    /// Centerline in world coordinates (net coordinates minus `netOffset`).
    pub shape: Vec<Point>,
    /// Indices into [`Net::lanes`].
    pub successors: Vec<usize>,
    pub predecessors: Vec<usize>,
    pub left: Option<usize>,
    pub right: Option<usize>,
    /// For an internal lane of a junction that gives its right of way (a `<request>`
    /// per link): the internal lanes of the links this lane's link must yield to,
    /// SUMO's `response`. `None` for normal lanes and where the junction does not say.
    pub yields_to: Option<Vec<usize>>,
}

/// One link of a junction: a connection from an incoming lane through its
/// junction-internal (`via`) lane, with what controls it.
#[derive(Debug, Clone, PartialEq)]
pub struct NetLink {
    /// Indices into [`Net::lanes`].
    pub from: usize,
    pub via: usize,
    /// The traffic light and the index of this link in its state string.
    pub signal: Option<(String, usize)>,
    /// SUMO's link state in the net (`M`, `m`, `=`, `s` stop, `w` all-way stop, …).
    pub state: char,
}

impl NetLink {
    /// Links where SUMO makes every vehicle stop before entering (a stop sign).
    pub fn is_stop(&self) -> bool {
        self.signal.is_none() && matches!(self.state, 's' | 'w')
    }
}

/// A parsed network.
#[derive(Debug, Clone)]
pub struct Net {
    pub name: String,
    /// Added to SUMO coordinates to get world coordinates (`−netOffset`).
    pub offset: Point,
    pub lanes: Vec<NetLane>,
    pub by_id: HashMap<String, usize>,
    /// Junction links that have a `via` lane (the ones states and stop signs refer to).
    pub links: Vec<NetLink>,
}

impl Net {
    pub fn lane(&self, sumo_id: &str) -> Option<&NetLane> {
        self.by_id.get(sumo_id).map(|&i| &self.lanes[i])
    }

    /// SUMO coordinates → world coordinates.
    pub fn to_world(&self, x: f64, y: f64) -> Point {
        [x + self.offset[0], y + self.offset[1]]
    }

    pub fn read(path: &Path) -> Result<Net, NetError> {
        let file = std::fs::File::open(path).map_err(|source| NetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let reader: Box<dyn BufRead> = if path.extension().is_some_and(|e| e == "gz") {
            Box::new(std::io::BufReader::new(flate2::read::MultiGzDecoder::new(
                file,
            )))
        } else {
            Box::new(std::io::BufReader::new(file))
        };
        let name = path
            .file_name()
            .map(|n| {
                n.to_string_lossy()
                    .trim_end_matches(".gz")
                    .trim_end_matches(".net.xml")
                    .to_string()
            })
            .unwrap_or_default();
        parse(reader, path, name)
    }
}

fn attr(e: &BytesStart, key: &[u8]) -> Option<String> {
    e.attributes()
        .flatten()
        .find(|a| a.key.as_ref() == key)
        .map(|a| {
            a.unescape_value()
                .map(|v| v.into_owned())
                .unwrap_or_else(|_| String::from_utf8_lossy(&a.value).into_owned())
        })
}

/// Whether a lane carries cars (or bicycles), from SUMO's allow/disallow lists.
fn lane_kind(allow: Option<&str>, disallow: Option<&str>, highway: bool) -> Option<LaneType> {
    let has = |list: Option<&str>, class: &str| {
        list.is_some_and(|l| l.split_whitespace().any(|c| c == class || c == "all"))
    };
    let cars = match allow {
        Some(_) => has(allow, "passenger"),
        None => !has(disallow, "passenger"),
    };
    let bikes = match allow {
        Some(_) => has(allow, "bicycle"),
        None => !has(disallow, "bicycle"),
    };
    if cars {
        Some(if highway {
            LaneType::Freeway
        } else {
            LaneType::SurfaceStreet
        })
    } else if bikes {
        Some(LaneType::BikeLane)
    } else {
        None
    }
}

fn parse_shape(
    path: &Path,
    lane: &str,
    shape: &str,
    offset: Point,
) -> Result<Vec<Point>, NetError> {
    let bad = || NetError::BadAttribute {
        path: path.to_path_buf(),
        lane: lane.to_string(),
        attribute: "shape",
        value: shape.chars().take(80).collect(),
    };
    shape
        .split_whitespace()
        .map(|pair| {
            let (x, y) = pair.split_once(',').ok_or_else(bad)?;
            let x: f64 = x.parse().map_err(|_| bad())?;
            let y: f64 = y
                .split(',')
                .next()
                .unwrap_or(y)
                .parse()
                .map_err(|_| bad())?; // 3-D shapes: drop z
            if !(x.is_finite() && y.is_finite()) {
                return Err(bad());
            }
            Ok([x + offset[0], y + offset[1]])
        })
        .collect()
}

struct Connection {
    from_edge: String,
    from_lane: String,
    to_edge: String,
    to_lane: String,
    via: Option<String>,
    tl: Option<String>,
    link_index: Option<usize>,
    state: char,
}

fn parse(reader: Box<dyn BufRead>, path: &Path, name: String) -> Result<Net, NetError> {
    let mut xml = quick_xml::Reader::from_reader(reader);
    let mut buf = Vec::new();
    let mut offset = [0.0, 0.0];
    let mut lanes: Vec<NetLane> = Vec::new();
    let mut connections: Vec<Connection> = Vec::new();
    let mut junctions: Vec<Junction> = Vec::new();
    // Whether the `<junction>` being read is one whose requests are kept.
    let mut in_junction = false;
    // The edge being read: (id, internal, highway).
    let mut edge: Option<(String, bool, bool)> = None;
    let xml_error =
        |xml: &quick_xml::Reader<Box<dyn BufRead>>, e: quick_xml::Error| NetError::Xml {
            path: path.to_path_buf(),
            position: xml.buffer_position(),
            message: e.to_string(),
        };
    loop {
        let event = xml
            .read_event_into(&mut buf)
            .map_err(|e| xml_error(&xml, e))?;
        match &event {
            Event::Start(e) | Event::Empty(e) => match e.name().as_ref() {
                b"location" => {
                    if let Some(v) = attr(e, b"netOffset") {
                        let mut parts = v.split(',').map(|p| p.parse::<f64>());
                        if let (Some(Ok(x)), Some(Ok(y))) = (parts.next(), parts.next()) {
                            offset = [-x, -y];
                        }
                    }
                }
                b"edge" => {
                    let id = attr(e, b"id").unwrap_or_default();
                    let function = attr(e, b"function");
                    let internal = function.as_deref() == Some("internal");
                    let usable = matches!(
                        function.as_deref(),
                        None | Some("normal") | Some("internal")
                    );
                    let highway = attr(e, b"type")
                        .is_some_and(|t| t.contains("motorway") || t.contains("trunk"));
                    edge = usable.then_some((id, internal, highway));
                    if matches!(event, Event::Empty(_)) {
                        edge = None;
                    }
                }
                b"lane" => {
                    if let Some((edge_id, internal, highway)) = &edge {
                        let id = attr(e, b"id").unwrap_or_default();
                        let kind = lane_kind(
                            attr(e, b"allow").as_deref(),
                            attr(e, b"disallow").as_deref(),
                            *highway,
                        );
                        if let Some(lane_type) = kind {
                            let shape = parse_shape(
                                path,
                                &id,
                                &attr(e, b"shape").unwrap_or_default(),
                                offset,
                            )?;
                            let index = attr(e, b"index").and_then(|v| v.parse().ok()).unwrap_or(0);
                            let speed = attr(e, b"speed")
                                .and_then(|v| v.parse().ok())
                                .unwrap_or(13.89);
                            if shape.len() >= 2 {
                                lanes.push(NetLane {
                                    sumo_id: id,
                                    edge: edge_id.clone(),
                                    index,
                                    internal: *internal,
                                    lane_type,
                                    speed,
                                    shape,
                                    successors: vec![],
                                    predecessors: vec![],
                                    left: None,
                                    right: None,
                                    yields_to: None,
                                });
                            }
                        }
                    }
                }
                b"junction" => {
                    // An internal junction (where a turn waits) lists the lanes it waits
                    // for, not its links; its requests belong to the junction around it.
                    in_junction = matches!(event, Event::Start(_)) && attr(e, b"type").as_deref() != Some("internal");
                    if in_junction {
                        junctions.push(Junction {
                            internal_lanes: attr(e, b"intLanes").unwrap_or_default().split_whitespace().map(str::to_string).collect(),
                            responses: Vec::new(),
                        });
                    }
                }
                b"request" if in_junction => {
                    if let (Some(index), Some(response)) = (attr(e, b"index").and_then(|v| v.parse().ok()), attr(e, b"response")) {
                        junctions.last_mut().expect("inside a junction").responses.push((index, response));
                    }
                }
                b"connection" => {
                    let get = |k: &[u8]| attr(e, k).unwrap_or_default();
                    connections.push(Connection {
                        from_edge: get(b"from"),
                        from_lane: get(b"fromLane"),
                        to_edge: get(b"to"),
                        to_lane: get(b"toLane"),
                        via: attr(e, b"via"),
                        tl: attr(e, b"tl"),
                        link_index: attr(e, b"linkIndex").and_then(|v| v.parse().ok()),
                        state: attr(e, b"state")
                            .and_then(|v| v.chars().next())
                            .unwrap_or('M'),
                    });
                }
                _ => {}
            },
            Event::End(e) if e.name().as_ref() == b"edge" => edge = None,
            Event::End(e) if e.name().as_ref() == b"junction" => in_junction = false,
            Event::Eof => break,
            _ => {}
        }
        buf.clear();
    }
    if lanes.is_empty() {
        return Err(NetError::NoLanes {
            path: path.to_path_buf(),
        });
    }
    let by_id: HashMap<String, usize> = lanes
        .iter()
        .enumerate()
        .map(|(i, l)| (l.sumo_id.clone(), i))
        .collect();
    let link = |from: usize, to: usize, lanes: &mut Vec<NetLane>| {
        if !lanes[from].successors.contains(&to) {
            lanes[from].successors.push(to);
            lanes[to].predecessors.push(from);
        }
    };
    let mut links = Vec::new();
    for c in &connections {
        let from = by_id
            .get(&format!("{}_{}", c.from_edge, c.from_lane))
            .copied();
        let to = by_id.get(&format!("{}_{}", c.to_edge, c.to_lane)).copied();
        let via = c.via.as_ref().and_then(|v| by_id.get(v)).copied();
        match (from, via, to) {
            (Some(f), Some(v), _) => {
                link(f, v, &mut lanes);
                // Only connections out of normal lanes are junction links: the ones out
                // of internal lanes continue a link already recorded.
                if !lanes[f].internal {
                    links.push(NetLink {
                        from: f,
                        via: v,
                        signal: c.tl.clone().zip(c.link_index),
                        state: c.state,
                    });
                }
            }
            (Some(f), None, Some(t)) => link(f, t, &mut lanes),
            _ => {}
        }
    }
    // Neighbours: adjacent indices on the same edge (index 0 is the rightmost lane).
    let mut by_edge: HashMap<(String, usize), usize> = HashMap::new();
    for (i, l) in lanes.iter().enumerate() {
        by_edge.insert((l.edge.clone(), l.index), i);
    }
    for i in 0..lanes.len() {
        let (edge, index) = (lanes[i].edge.clone(), lanes[i].index);
        lanes[i].left = by_edge.get(&(edge.clone(), index + 1)).copied();
        lanes[i].right = index
            .checked_sub(1)
            .and_then(|j| by_edge.get(&(edge, j)).copied());
    }
    right_of_way(&mut lanes, &by_id, &links, &junctions);
    Ok(Net {
        name,
        offset,
        lanes,
        by_id,
        links,
    })
}

/// A junction's internal lanes in the order of its links, and each link's `response`:
/// a bit per link, link 0 rightmost, set where this link must yield to that one.
struct Junction {
    internal_lanes: Vec<String>,
    responses: Vec<(usize, String)>,
}

/// Sets [`NetLane::yields_to`] of every internal lane of the links of `junctions`.
fn right_of_way(lanes: &mut [NetLane], by_id: &HashMap<String, usize>, links: &[NetLink], junctions: &[Junction]) {
    // A link drives its via lane and, where it waits inside the junction, the internal
    // lane after it; the junction lists one of them in its link's place.
    let link_lanes: Vec<Vec<usize>> = links
        .iter()
        .map(|link| {
            let mut driven = vec![link.via];
            while let Some(&next) = lanes[*driven.last().expect("one at least")].successors.iter().find(|&&n| lanes[n].internal) {
                if driven.contains(&next) || driven.len() > 4 {
                    break;
                }
                driven.push(next);
            }
            driven
        })
        .collect();
    let mut link_of_lane: HashMap<usize, usize> = HashMap::new();
    for (k, driven) in link_lanes.iter().enumerate() {
        for &lane in driven {
            link_of_lane.insert(lane, k);
        }
    }
    for junction in junctions {
        // The junction's link positions → our links (a pedestrian crossing has none).
        let at: Vec<Option<usize>> = junction
            .internal_lanes
            .iter()
            .map(|id| by_id.get(id).and_then(|lane| link_of_lane.get(lane)).copied())
            .collect();
        for (index, response) in &junction.responses {
            let Some(Some(link)) = at.get(*index) else { continue };
            let mut yields: Vec<usize> = response
                .bytes()
                .rev()
                .enumerate()
                .filter(|&(_, bit)| bit == b'1')
                .filter_map(|(foe, _)| at.get(foe).copied().flatten())
                .flat_map(|foe| link_lanes[foe].iter().copied())
                .collect();
            yields.sort_unstable();
            yields.dedup();
            for &lane in &link_lanes[*link] {
                lanes[lane].yields_to = Some(yields.clone());
            }
        }
    }
}

/// A network from its XML text (tests).
#[cfg(test)]
pub(crate) fn parse_str(xml: &str) -> Net {
    parse(Box::new(std::io::Cursor::new(xml.as_bytes().to_vec())), Path::new("test.net.xml"), "test".into()).unwrap()
}

#[cfg(test)]
/// A straight road a → b with way, a minor road c → d crossing it whose link waits
/// inside the junction (via `:J_1_0`, then `:J_3_0`), and a crossing (position 2)
/// that is no lane of ours.
pub(crate) const CROSSING: &str = r#"<net version="1.20">
<location netOffset="0.00,0.00" convBoundary="0,0,100,100" origBoundary="0,0,1,1" projParameter="!"/>
<edge id=":J_0" function="internal"><lane id=":J_0_0" index="0" speed="13.89" length="10" shape="45,0 55,0"/></edge>
<edge id=":J_1" function="internal"><lane id=":J_1_0" index="0" speed="8" length="5" shape="50,-5 50,0"/></edge>
<edge id=":J_3" function="internal"><lane id=":J_3_0" index="0" speed="8" length="5" shape="50,0 50,5"/></edge>
<edge id="a" from="X" to="J"><lane id="a_0" index="0" speed="13.89" length="45" shape="0,0 45,0"/></edge>
<edge id="b" from="J" to="Y"><lane id="b_0" index="0" speed="13.89" length="45" shape="55,0 100,0"/></edge>
<edge id="c" from="Z" to="J"><lane id="c_0" index="0" speed="13.89" length="45" shape="50,-50 50,-5"/></edge>
<edge id="d" from="J" to="W"><lane id="d_0" index="0" speed="13.89" length="45" shape="50,5 50,50"/></edge>
<junction id="J" type="priority" x="50" y="0" incLanes="a_0 c_0" intLanes=":J_0_0 :J_3_0 :J_c0_0">
    <request index="0" response="000" foes="010" cont="0"/>
    <request index="1" response="001" foes="001" cont="1"/>
    <request index="2" response="011" foes="011" cont="0"/>
</junction>
<junction id=":J_3_0" type="internal" x="50" y="0" incLanes=":J_1_0 a_0" intLanes=":J_0_0"/>
<connection from="a" to="b" fromLane="0" toLane="0" via=":J_0_0" dir="s" state="M"/>
<connection from="c" to="d" fromLane="0" toLane="0" via=":J_1_0" dir="s" state="m"/>
<connection from=":J_0" to="b" fromLane="0" toLane="0" dir="s" state="M"/>
<connection from=":J_1" to="d" fromLane="0" toLane="0" via=":J_3_0" dir="s" state="m"/>
<connection from=":J_3" to="d" fromLane="0" toLane="0" dir="s" state="M"/>
</net>"#;

#[cfg(test)]
mod tests {
    use super::*;

    const NET: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<net version="1.20">
    <location netOffset="-100.00,-200.00" convBoundary="0,0,100,100" origBoundary="0,0,1,1" projParameter="!"/>
    <edge id=":J_0" function="internal">
        <lane id=":J_0_0" index="0" speed="8.00" length="5.00" shape="50.00,-1.60 55.00,-1.60"/>
    </edge>
    <edge id="a" from="X" to="J" priority="1">
        <lane id="a_0" index="0" speed="13.89" length="50.00" shape="0.00,-1.60 50.00,-1.60"/>
        <lane id="a_1" index="1" speed="13.89" length="50.00" shape="0.00,1.60 50.00,1.60"/>
        <lane id="a_2" index="2" allow="pedestrian" speed="2.00" length="50.00" shape="0.00,4.00 50.00,4.00"/>
    </edge>
    <edge id="b" from="J" to="Y" priority="1" type="highway.motorway">
        <lane id="b_0" index="0" speed="30.00" length="45.00" shape="55.00,-1.60 100.00,-1.60,3.0"/>
    </edge>
    <edge id="w" function="walkingarea"><lane id="w_0" index="0" speed="1" length="1" shape="0,0 1,1"/></edge>
    <connection from="a" to="b" fromLane="0" toLane="0" via=":J_0_0" tl="J" linkIndex="3" dir="s" state="o"/>
    <connection from="a" to="b" fromLane="1" toLane="0" via=":J_0_0" dir="s" state="s"/>
    <connection from=":J_0" to="b" fromLane="0" toLane="0" dir="s" state="M"/>
</net>"#;

    fn net() -> Net {
        parse(
            Box::new(std::io::Cursor::new(NET.as_bytes().to_vec())),
            Path::new("test.net.xml"),
            "test".into(),
        )
        .unwrap()
    }

    #[test]
    fn reads_multi_member_gzip() {
        use std::io::Write;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("two.net.xml.gz");
        let (head, tail) = NET.split_at(NET.len() / 2);
        let mut bytes = Vec::new();
        for part in [head, tail] {
            let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
            gz.write_all(part.as_bytes()).unwrap();
            bytes.extend(gz.finish().unwrap());
        }
        std::fs::write(&path, bytes).unwrap();
        let n = Net::read(&path).unwrap();
        assert_eq!(n.name, "two");
        assert_eq!(n.lanes.len(), net().lanes.len());
    }

    #[test]
    fn lanes_topology_and_offset() {
        let n = net();
        let ids: Vec<&str> = n.lanes.iter().map(|l| l.sumo_id.as_str()).collect();
        assert_eq!(
            ids,
            [":J_0_0", "a_0", "a_1", "b_0"],
            "sidewalks and walking areas are dropped"
        );
        let a0 = n.lane("a_0").unwrap();
        assert_eq!(a0.shape[0], [100.0, 198.4], "netOffset is undone");
        assert_eq!(n.lanes[a0.successors[0]].sumo_id, ":J_0_0");
        let via = n.lane(":J_0_0").unwrap();
        assert!(via.internal);
        assert_eq!(n.lanes[via.successors[0]].sumo_id, "b_0");
        assert_eq!(n.lanes[a0.left.unwrap()].sumo_id, "a_1");
        assert_eq!(
            n.lane("a_1")
                .unwrap()
                .right
                .map(|i| n.lanes[i].sumo_id.as_str()),
            Some("a_0")
        );
        assert_eq!(n.lane("b_0").unwrap().lane_type, LaneType::Freeway);
        let via = n.by_id[":J_0_0"];
        assert_eq!(
            n.links,
            [
                NetLink {
                    from: n.by_id["a_0"],
                    via,
                    signal: Some(("J".into(), 3)),
                    state: 'o'
                },
                NetLink {
                    from: n.by_id["a_1"],
                    via,
                    signal: None,
                    state: 's'
                },
            ],
            "links out of normal lanes, with their light and state; the internal continuation is no link"
        );
        assert!(!n.links[0].is_stop() && n.links[1].is_stop());
        assert_eq!(
            n.lane("b_0").unwrap().shape[1],
            [200.0, 198.4],
            "z is dropped"
        );
    }


    #[test]
    fn right_of_way_follows_the_junction_s_responses() {
        let n = parse_str(CROSSING);
        let yields = |id: &str| {
            n.lane(id).unwrap().yields_to.as_ref().map(|y| y.iter().map(|&l| n.lanes[l].sumo_id.as_str()).collect::<Vec<_>>())
        };
        assert_eq!(yields(":J_0_0"), Some(vec![]), "the major road's link yields to none");
        assert_eq!(yields(":J_1_0"), Some(vec![":J_0_0"]), "the minor link yields to the major one");
        assert_eq!(yields(":J_3_0"), Some(vec![":J_0_0"]), "and so does the lane it waits on");
        assert_eq!(yields("a_0"), None, "a normal lane has no right of way of its own");
        // The plain net has no requests: its internal lane does not say.
        assert_eq!(net().lane(":J_0_0").unwrap().yields_to, None);
    }
}
