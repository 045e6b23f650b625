//! From SUMO's floating-car data (FCD, CSV) to object tracks on a 10 Hz step grid.
//!
//! Conversions (each tested): FCD `x, y` is the **front-bumper centre** and `angle` is
//! degrees clockwise from north, so `heading = rad(90° − angle)` and
//! `centre = front − L/2 · (cos h, sin h)`. A vehicle that teleports (SUMO removes and
//! re-inserts gridlocked vehicles) or skips steps is split into separate tracks at the
//! jump, so no track ever contains a position jump.

use prospect_core::scenario::{ObjectType, Point};
use std::collections::HashMap;
use std::io::BufRead;
use std::path::{Path, PathBuf};

/// Simulation step: 0.1 s.
pub const DT: f64 = 0.1;

#[derive(Debug, thiserror::Error)]
pub enum FcdError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: line {line}: {message}")]
    Format {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// Size and class of a SUMO vehicle type.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleClass {
    pub object_type: ObjectType,
    pub length: f32,
    pub width: f32,
}

/// One FCD row, converted to the box centre and a heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub step: u32,
    pub center: Point,
    pub heading: f64,
    pub speed: f64,
    /// Index of the lane in the network, if the lane is a mapped one.
    pub lane: Option<u32>,
}

/// FCD angle (degrees, clockwise from north) → heading (radians, counter-clockwise from east).
pub fn heading_from_angle(angle_deg: f64) -> f64 {
    prospect_core::geometry::wrap_angle((90.0 - angle_deg).to_radians())
}

/// Front-bumper centre → box centre.
pub fn center_from_front(front: Point, heading: f64, length: f64) -> Point {
    [
        front[0] - length / 2.0 * heading.cos(),
        front[1] - length / 2.0 * heading.sin(),
    ]
}

/// A contiguous run of samples of one vehicle: consecutive steps, no jumps.
#[derive(Debug, Clone, PartialEq)]
pub struct SimTrack {
    /// Stable id: the track's index in [`split_tracks`]'s output.
    pub id: i64,
    pub vehicle: String,
    pub class: VehicleClass,
    pub first_step: u32,
    pub samples: Vec<Sample>,
}

impl SimTrack {
    pub fn last_step(&self) -> u32 {
        self.first_step + self.samples.len() as u32 - 1
    }

    /// The sample at `step`, if the track covers it.
    pub fn at(&self, step: u32) -> Option<&Sample> {
        step.checked_sub(self.first_step)
            .and_then(|i| self.samples.get(i as usize))
    }

    /// The samples of the window `start..start + 91` (the track must cover it).
    pub fn window(&self, start: u32) -> &[Sample] {
        let from = (start - self.first_step) as usize;
        &self.samples[from..from + prospect_core::scenario::NUM_STEPS]
    }

    /// Whether the track covers every step of `start..start + len`.
    pub fn covers(&self, start: u32, len: u32) -> bool {
        start >= self.first_step && start + len - 1 <= self.last_step()
    }
}

/// Reads an FCD CSV file (`--fcd-output X.csv`) into per-vehicle samples, in order.
///
/// `classify` maps a vType id to its class (unknown types are skipped), `lane_index`
/// maps a SUMO lane id to the network's lane index, `to_world` maps net to world.
pub fn read_fcd_csv(
    path: &Path,
    classify: &dyn Fn(&str) -> Option<VehicleClass>,
    lane_index: &dyn Fn(&str) -> Option<u32>,
    to_world: &dyn Fn(f64, f64) -> Point,
) -> Result<HashMap<String, (VehicleClass, Vec<Sample>)>, FcdError> {
    let io = |source| FcdError::Io {
        path: path.to_path_buf(),
        source,
    };
    let reader = std::io::BufReader::with_capacity(1 << 20, std::fs::File::open(path).map_err(io)?);
    let mut lines = reader.lines();
    let header = match lines.next() {
        Some(line) => line.map_err(io)?,
        None => return Ok(HashMap::new()),
    };
    let columns: Vec<&str> = header.split(';').collect();
    let find = |name: &str| {
        columns.iter().position(|c| *c == name).ok_or_else(|| FcdError::Format {
            path: path.to_path_buf(),
            line: 1,
            message: format!("missing column {name} (run sumo with --fcd-output.attributes x,y,angle,type,speed,lane)"),
        })
    };
    let (c_time, c_id, c_x, c_y) = (
        find("timestep_time")?,
        find("vehicle_id")?,
        find("vehicle_x")?,
        find("vehicle_y")?,
    );
    let (c_angle, c_type, c_speed, c_lane) = (
        find("vehicle_angle")?,
        find("vehicle_type")?,
        find("vehicle_speed")?,
        find("vehicle_lane")?,
    );
    let mut vehicles: HashMap<String, (VehicleClass, Vec<Sample>)> = HashMap::new();
    let mut classes: HashMap<String, Option<VehicleClass>> = HashMap::new();
    for (n, line) in lines.enumerate() {
        let line = line.map_err(io)?;
        let fields: Vec<&str> = line.split(';').collect();
        // Steps without vehicles come as rows with empty vehicle fields.
        if fields.get(c_id).is_none_or(|id| id.is_empty()) {
            continue;
        }
        let bad = |message: String| FcdError::Format {
            path: path.to_path_buf(),
            line: n + 2,
            message,
        };
        let number = |c: usize| -> Result<f64, FcdError> {
            let text = fields.get(c).copied().unwrap_or("");
            text.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("column {} is not a number: {text:?}", columns[c])))
        };
        let text = |c: usize| {
            fields
                .get(c)
                .copied()
                .ok_or_else(|| bad(format!("the row has no column {}", columns[c])))
        };
        let vtype = text(c_type)?;
        let class = classes
            .entry(vtype.to_string())
            .or_insert_with(|| classify(vtype))
            .clone();
        let Some(class) = class else { continue };
        let time = number(c_time)?;
        let heading = heading_from_angle(number(c_angle)?);
        let front = to_world(number(c_x)?, number(c_y)?);
        let sample = Sample {
            step: (time / DT).round() as u32,
            center: center_from_front(front, heading, f64::from(class.length)),
            heading,
            speed: number(c_speed)?,
            lane: lane_index(text(c_lane)?),
        };
        vehicles
            .entry(fields[c_id].to_string())
            .or_insert_with(|| (class, Vec::new()))
            .1
            .push(sample);
    }
    Ok(vehicles)
}

/// Whether the move from `a` to the next step `b` is physically possible at 10 Hz.
pub fn plausible_step(a: &Sample, b: &Sample) -> bool {
    let d = ((b.center[0] - a.center[0]).powi(2) + (b.center[1] - a.center[1]).powi(2)).sqrt();
    // Travel at the faster of the two speeds, 50% slack, plus room for a sublane move
    // and for the box centre swinging round in a tight turn.
    d <= a.speed.max(b.speed) * DT * 1.5 + 1.0
}

/// Statistics of the splitting.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SplitStats {
    pub vehicles: usize,
    pub tracks: usize,
    /// Splits at a position jump (teleports).
    pub jumps: usize,
    /// Splits at missing steps.
    pub gaps: usize,
}

/// Splits each vehicle's samples into contiguous, jump-free tracks, sorted by vehicle
/// id then time, and numbers them.
pub fn split_tracks(
    vehicles: HashMap<String, (VehicleClass, Vec<Sample>)>,
) -> (Vec<SimTrack>, SplitStats) {
    let mut names: Vec<String> = vehicles.keys().cloned().collect();
    names.sort_by(|a, b| natural_key(a).cmp(&natural_key(b)));
    let mut vehicles = vehicles;
    let mut stats = SplitStats {
        vehicles: names.len(),
        ..SplitStats::default()
    };
    let mut tracks = Vec::new();
    for name in names {
        let (class, mut samples) = vehicles.remove(&name).expect("name came from the map");
        samples.sort_by_key(|s| s.step);
        samples.dedup_by_key(|s| s.step);
        let mut start = 0;
        for i in 1..=samples.len() {
            let split = if i == samples.len() {
                true
            } else if samples[i].step != samples[i - 1].step + 1 {
                stats.gaps += 1;
                true
            } else if !plausible_step(&samples[i - 1], &samples[i]) {
                stats.jumps += 1;
                true
            } else {
                false
            };
            if split {
                tracks.push(SimTrack {
                    id: tracks.len() as i64,
                    vehicle: name.clone(),
                    class: class.clone(),
                    first_step: samples[start].step,
                    samples: samples[start..i].to_vec(),
                });
                start = i;
            }
        }
    }
    stats.tracks = tracks.len();
    (tracks, stats)
}

/// Sorts "veh2" before "veh10".
fn natural_key(s: &str) -> (String, u64, String) {
    let digits_at = s.find(|c: char| c.is_ascii_digit()).unwrap_or(s.len());
    let (prefix, rest) = s.split_at(digits_at);
    let end = rest
        .find(|c: char| !c.is_ascii_digit())
        .unwrap_or(rest.len());
    (
        prefix.to_string(),
        rest[..end].parse().unwrap_or(0),
        rest[end..].to_string(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn car() -> VehicleClass {
        VehicleClass {
            object_type: ObjectType::Vehicle,
            length: 4.0,
            width: 1.8,
        }
    }

    #[test]
    fn angle_to_heading() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(
            close(heading_from_angle(0.0), std::f64::consts::FRAC_PI_2),
            "north"
        );
        assert!(close(heading_from_angle(90.0), 0.0), "east");
        assert!(
            close(heading_from_angle(180.0), -std::f64::consts::FRAC_PI_2),
            "south"
        );
        assert!(
            close(heading_from_angle(270.0).abs(), std::f64::consts::PI),
            "west"
        );
        assert!(
            close(heading_from_angle(45.0), std::f64::consts::FRAC_PI_4),
            "north-east"
        );
    }

    #[test]
    fn front_bumper_to_centre() {
        // Heading east, front at x = 10: the centre is half a length behind.
        let c = center_from_front([10.0, 5.0], 0.0, 4.0);
        assert!((c[0] - 8.0).abs() < 1e-12 && (c[1] - 5.0).abs() < 1e-12);
        // Heading north (FCD angle 0).
        let c = center_from_front([0.0, 0.0], heading_from_angle(0.0), 5.0);
        assert!(c[0].abs() < 1e-12 && (c[1] + 2.5).abs() < 1e-12);
    }

    fn sample(step: u32, x: f64, speed: f64) -> Sample {
        Sample {
            step,
            center: [x, 0.0],
            heading: 0.0,
            speed,
            lane: None,
        }
    }

    #[test]
    fn teleports_and_gaps_split_tracks() {
        // 10 m/s for 20 steps, a 60 m teleport, 10 more steps, a 5-step gap, 5 more.
        let mut s: Vec<Sample> = (0..20).map(|k| sample(k, k as f64, 10.0)).collect();
        s.extend((20..30).map(|k| sample(k, 60.0 + k as f64, 10.0)));
        s.extend((35..40).map(|k| sample(k, 60.0 + k as f64, 10.0)));
        let mut v = HashMap::new();
        v.insert("veh7".to_string(), (car(), s));
        v.insert(
            "veh10".to_string(),
            (car(), (0..5).map(|k| sample(k, k as f64, 10.0)).collect()),
        );
        let (tracks, stats) = split_tracks(v);
        assert_eq!(
            stats,
            SplitStats {
                vehicles: 2,
                tracks: 4,
                jumps: 1,
                gaps: 1
            }
        );
        let spans: Vec<(&str, u32, u32)> = tracks
            .iter()
            .map(|t| (t.vehicle.as_str(), t.first_step, t.last_step()))
            .collect();
        assert_eq!(
            spans,
            [
                ("veh7", 0, 19),
                ("veh7", 20, 29),
                ("veh7", 35, 39),
                ("veh10", 0, 4)
            ]
        );
        assert_eq!(
            tracks.iter().map(|t| t.id).collect::<Vec<_>>(),
            [0, 1, 2, 3]
        );
        for t in &tracks {
            assert!(t.samples.windows(2).all(|w| plausible_step(&w[0], &w[1])));
        }
    }

    #[test]
    fn reads_fcd_csv_and_converts() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fcd.csv");
        std::fs::write(
            &path,
            "timestep_time;vehicle_angle;vehicle_id;vehicle_lane;vehicle_speed;vehicle_type;vehicle_x;vehicle_y\n\
             0.00;;;;;;;\n\
             0.10;90.00;v1;a_0;10.00;car;12.00;-1.60\n\
             0.20;90.00;v1;a_0;10.00;car;13.00;-1.60\n\
             0.20;0.00;p1;w_0;1.00;ped;0.00;0.00\n",
        )
        .unwrap();
        let classify = |t: &str| (t == "car").then(car);
        let lane = |l: &str| (l == "a_0").then_some(3);
        let world = |x: f64, y: f64| [x + 1000.0, y + 2000.0];
        let v = read_fcd_csv(&path, &classify, &lane, &world).unwrap();
        assert_eq!(v.len(), 1, "unknown vehicle types are skipped");
        let samples = &v["v1"].1;
        assert_eq!(samples[0].step, 1);
        assert_eq!(samples[1].center, [1011.0, 1998.4]);
        assert_eq!(samples[1].lane, Some(3));

        std::fs::write(&path, "timestep_time;vehicle_id\n0.1;v1\n").unwrap();
        let e = read_fcd_csv(&path, &classify, &lane, &world).unwrap_err();
        assert!(e.to_string().contains("missing column vehicle_x"), "{e}");
    }
}
