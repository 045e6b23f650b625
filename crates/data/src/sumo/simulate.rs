//! Running SUMO: networks (generated or shipped with SUMO), demand, and the simulation
//! with the settings that gave realistic motion (see docs/data.md).

use super::install::{InstallError, Sumo, run};
use super::net::Net;
use super::tracks::VehicleClass;
use prospect_core::scenario::ObjectType;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::Stdio;

/// Where a road network comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NetSource {
    /// A `.net.xml` (or `.net.xml.gz`) the user brings.
    File(PathBuf),
    /// A real OSM-derived network shipped inside the SUMO package.
    Shipped(&'static str),
    /// A synthetic network made by `netgenerate`.
    Generated(&'static str),
    /// A real network of the RESCO benchmark, from the sumo-rl package.
    Resco(&'static str),
}

/// Real-world networks inside the SUMO package: (name, path under `SUMO_HOME`).
pub const SHIPPED_NETS: &[(&str, &str)] = &[
    ("berlin", "tools/game/DRT/osm.net.xml"),
    ("braunschweig", "tools/game/bs3d/bs.net.xml"),
    ("ingolstadt", "tools/game/fkk_in/ingolstadt.net.xml.gz"),
    ("berlin-a10", "tools/game/A10KW/osm.net.xml"),
    (
        "braunschweig-fokr",
        "tools/game/fokr_bs_demo/fokr_bs.net.xml.gz",
    ),
    // Signalised designs shipped with SUMO's game and scenario tools: small, but each a
    // different layout and signal program (the signals plan, docs/data.md).
    ("cross", "tools/game/cross/cross.net.xml"),
    ("corridor", "tools/game/corridor/corridor.net.xml"),
    ("square", "tools/game/square/square.net.xml"),
    ("grid6", "tools/game/grid6/grid6.net.xml"),
    ("ramp", "tools/game/ramp/ramp.net.xml"),
    ("rilsa-1", "tools/sumolib/scenario/scenarios/RealWorld/RiLSA_example1/net.net.xml"),
    ("rilsa-2", "tools/sumolib/scenario/scenarios/RealWorld/RiLSA_example2/net.net.xml"),
    ("rilsa-3", "tools/sumolib/scenario/scenarios/RealWorld/RiLSA_example3/net.net.xml"),
    ("rilsa-4", "tools/sumolib/scenario/scenarios/RealWorld/RiLSA_example4/net.net.xml"),
];

/// The real-world networks of the RESCO traffic-signal benchmark (Ault & Sharon, NeurIPS
/// 2021 Datasets and Benchmarks), cut from the TAPAS Cologne and InTAS Ingolstadt
/// scenarios with their real signal programs: (name, path in the sumo-rl package). The
/// three Cologne networks are three separate parts of the city; ingolstadt21 holds the
/// benchmark's ingolstadt1 and ingolstadt7, so only it is listed.
pub const RESCO_NETS: &[(&str, &str)] = &[
    ("cologne1", "nets/RESCO/cologne1/cologne1.net.xml"),
    ("cologne3", "nets/RESCO/cologne3/cologne3.net.xml"),
    ("cologne8", "nets/RESCO/cologne8/cologne8.net.xml"),
    ("ingolstadt21", "nets/RESCO/ingolstadt21/ingolstadt21.net.xml"),
];

/// netgenerate's random planar layout (the seed picks the layout).
const RANDOM_LAYOUT: &[&str] = &[
    "--rand",
    "--rand.iterations",
    "120",
    "--rand.min-distance",
    "90",
    "--rand.max-distance",
    "220",
];

/// The generated families built with netgenerate's turnarounds; every other one is
/// built `--no-turnarounds`.
const KEEPS_TURNAROUNDS: &[&str] = &["random-turnarounds"];

/// Synthetic layouts: (name, netgenerate arguments in groups, joined in order).
pub const GENERATED_NETS: &[(&str, &[&[&str]])] = &[
    (
        "grid-priority",
        &[&[
            "--grid",
            "--grid.number",
            "4",
            "--grid.length",
            "160",
            "-j",
            "priority",
            "--random-priority",
        ]],
    ),
    (
        "grid-rbl",
        &[&[
            "--grid",
            "--grid.number",
            "4",
            "--grid.length",
            "120",
            "-j",
            "right_before_left",
            "-L",
            "1",
        ]],
    ),
    (
        "grid-tls",
        &[&[
            "--grid",
            "--grid.number",
            "4",
            "--grid.length",
            "180",
            "-j",
            "traffic_light",
            "--tls.guess",
        ]],
    ),
    (
        "grid-stop",
        &[&[
            "--grid",
            "--grid.number",
            "4",
            "--grid.length",
            "150",
            "-j",
            "priority_stop",
            "--random-priority",
        ]],
    ),
    (
        "spider",
        &[&[
            "--spider",
            "--spider.arm-number",
            "6",
            "--spider.circle-number",
            "4",
            "--spider.space-radius",
            "90",
        ]],
    ),
    ("random", &[RANDOM_LAYOUT]),
    // The same layouts (seed for seed) with their turnaround connections kept, as the
    // real networks keep theirs: routes then turn around where SUMO's routing would.
    ("random-turnarounds", &[RANDOM_LAYOUT]),
    // Random layouts whose busier junctions are signalised (netgenerate's guess: about
    // 85 % of them), with 1 or 2 lanes per road.
    (
        "random-tls",
        &[RANDOM_LAYOUT, &["--random-lanenumber", "--tls.guess"]],
    ),
    (
        "spider-tls",
        &[&[
            "--spider",
            "--spider.arm-number",
            "5",
            "--spider.circle-number",
            "3",
            "--spider.space-radius",
            "110",
            "--tls.guess",
        ]],
    ),
    (
        "grid-3x3",
        &[&[
            "--grid",
            "--grid.number",
            "3",
            "--grid.length",
            "150",
            "-j",
            "priority",
        ]],
    ),
];

impl NetSource {
    /// `shipped:NAME`, `generated:NAME`, `resco:NAME`, or a path.
    pub fn parse(text: &str) -> Result<NetSource, String> {
        let shipped = || SHIPPED_NETS.iter().map(|n| n.0);
        let generated = || GENERATED_NETS.iter().map(|n| n.0);
        let resco = || RESCO_NETS.iter().map(|n| n.0);
        if let Some(name) = text.strip_prefix("shipped:") {
            return known("shipped", name, shipped).map(NetSource::Shipped);
        }
        if let Some(name) = text.strip_prefix("generated:") {
            return known("generated", name, generated).map(NetSource::Generated);
        }
        if let Some(name) = text.strip_prefix("resco:") {
            return known("RESCO", name, resco).map(NetSource::Resco);
        }
        Ok(NetSource::File(PathBuf::from(text)))
    }

    /// The network's name in scenario sources and splits.
    pub fn name(&self) -> String {
        match self {
            NetSource::File(p) => {
                let f = p
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default();
                f.trim_end_matches(".gz")
                    .trim_end_matches(".net.xml")
                    .to_string()
            }
            NetSource::Shipped(n) | NetSource::Generated(n) | NetSource::Resco(n) => n.to_string(),
        }
    }

    /// The `.net.xml` path, generating the network into `workdir` when needed.
    pub fn materialise(
        &self,
        sumo: &Sumo,
        workdir: &Path,
        seed: u64,
    ) -> Result<PathBuf, InstallError> {
        match self {
            NetSource::File(p) => Ok(p.clone()),
            NetSource::Shipped(name) => Ok(sumo.home.join(entry_of(SHIPPED_NETS, name))),
            NetSource::Resco(name) => Ok(sumo.ensure_sumo_rl()?.join(entry_of(RESCO_NETS, name))),
            NetSource::Generated(name) => {
                let args: Vec<&str> = entry_of(GENERATED_NETS, name).concat();
                let out = workdir.join(format!("{name}.net.xml"));
                let mut cmd = sumo.command("netgenerate");
                cmd.args(args.iter());
                if !KEEPS_TURNAROUNDS.contains(name) {
                    cmd.arg("--no-turnarounds");
                }
                cmd.arg("--seed")
                    .arg(seed.to_string())
                    .arg("-o")
                    .arg(&out);
                if !args.contains(&"-L") {
                    cmd.args(["-L", "2"]);
                }
                run("netgenerate", &mut cmd)?;
                Ok(out)
            }
        }
    }
}

fn names<'a>(it: impl Iterator<Item = &'a str>) -> String {
    it.collect::<Vec<_>>().join(", ")
}

/// `name` as the table's own `&'static str`, or an error listing the table's names.
fn known<I: Iterator<Item = &'static str>>(
    kind: &str,
    name: &str,
    table: impl Fn() -> I,
) -> Result<&'static str, String> {
    table()
        .find(|n| *n == name)
        .ok_or_else(|| format!("unknown {kind} network {name:?}; known: {}", names(table())))
}

/// What a table of (name, entry) holds for a parsed network name.
fn entry_of<T: Copy>(table: &[(&str, T)], name: &str) -> T {
    table.iter().find(|(n, _)| *n == name).expect("a parsed name").1
}

/// The vehicle mix: (vType id, share, length, width, max speed, accel, decel).
pub const VEHICLE_MIX: &[(&str, f64, f32, f32, f64, f64, f64)] = &[
    ("car", 0.70, 4.6, 1.8, 50.0, 2.6, 4.5),
    ("van", 0.12, 5.2, 2.0, 40.0, 2.0, 4.0),
    ("truck", 0.07, 9.5, 2.5, 25.0, 1.3, 4.0),
    ("bus", 0.04, 12.0, 2.55, 25.0, 1.2, 4.0),
    ("motorcycle", 0.07, 2.2, 0.8, 50.0, 3.5, 6.0),
];

/// The class of a vType of [`VEHICLE_MIX`].
pub fn vehicle_class(vtype: &str) -> Option<VehicleClass> {
    VEHICLE_MIX
        .iter()
        .find(|m| m.0 == vtype)
        .map(|m| VehicleClass {
            object_type: ObjectType::Vehicle,
            length: m.2,
            width: m.3,
        })
}

/// The additional file defining the mix, every type with the IDM car-following model.
fn vtypes_xml() -> String {
    let mut xml = String::from("<additional>\n  <vTypeDistribution id=\"mix\">\n");
    for (id, p, length, width, vmax, accel, decel) in VEHICLE_MIX {
        xml += &format!(
            "    <vType id=\"{id}\" probability=\"{p}\" length=\"{length}\" width=\"{width}\" maxSpeed=\"{vmax}\" \
             accel=\"{accel}\" decel=\"{decel}\" carFollowModel=\"IDM\" vClass=\"passenger\" minGap=\"2.0\" \
             speedDev=\"0.1\"/>\n"
        );
    }
    xml + "  </vTypeDistribution>\n</additional>\n"
}

#[derive(Debug, Clone)]
pub struct SimulationConfig {
    /// Simulated time after the warm-up, hours.
    pub hours: f64,
    pub seed: u64,
    /// Time to let the network fill before anything is recorded, seconds.
    pub warmup_s: f64,
    /// Vehicles inserted per second per km² of network area.
    pub demand_per_km2: f64,
    /// Inserted vehicles per second, bounds.
    pub min_rate: f64,
    pub max_rate: f64,
}

impl Default for SimulationConfig {
    fn default() -> Self {
        SimulationConfig {
            hours: 1.0,
            seed: 1,
            warmup_s: 120.0,
            demand_per_km2: 0.75,
            min_rate: 0.45,
            max_rate: 4.0,
        }
    }
}

impl SimulationConfig {
    /// Insertion rate for a network: by area, within bounds (small nets still need
    /// traffic; big ones gridlock above a few vehicles per second).
    pub fn rate(&self, net: &Net) -> f64 {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in net.lanes.iter().flat_map(|l| l.shape.iter()) {
            for i in 0..2 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
        let area_km2 = ((hi[0] - lo[0]) * (hi[1] - lo[1]) / 1e6).max(0.0);
        (self.demand_per_km2 * area_km2).clamp(self.min_rate, self.max_rate)
    }

    pub fn end_s(&self) -> f64 {
        self.warmup_s + self.hours * 3600.0
    }
}

/// What a simulation produced.
#[derive(Debug, Clone)]
pub struct Simulation {
    pub fcd: PathBuf,
    /// Every switch of every traffic light (`SaveTLSSwitchStates`).
    pub signals: PathBuf,
    pub rate: f64,
    pub end_s: f64,
    /// Wall-clock seconds SUMO ran.
    pub sumo_wall_s: f64,
}

/// Demand + simulation of `net_path` into `workdir/fcd.csv`. `progress` gets the
/// simulated time in seconds as SUMO reports it.
pub fn simulate(
    sumo: &Sumo,
    net_path: &Path,
    net: &Net,
    workdir: &Path,
    config: &SimulationConfig,
    progress: &dyn Fn(f64),
) -> Result<Simulation, InstallError> {
    let io = |e: std::io::Error| InstallError::Spawn {
        program: workdir.display().to_string(),
        source: e,
    };
    std::fs::create_dir_all(workdir).map_err(io)?;
    let vtypes = workdir.join("vtypes.add.xml");
    std::fs::write(&vtypes, vtypes_xml()).map_err(io)?;
    let rate = config.rate(net);
    let end_s = config.end_s();
    let routes = workdir.join("routes.rou.xml");
    run(
        "randomTrips.py",
        sumo.random_trips()
            .arg("-n")
            .arg(net_path)
            .arg("-o")
            .arg(workdir.join("trips.xml"))
            .arg("-r")
            .arg(&routes)
            .args(["--begin", "0", "--end"])
            .arg(format!("{end_s}"))
            .arg("--period")
            .arg(format!("{:.4}", 1.0 / rate))
            .args([
                "--fringe-factor",
                "5",
                "--min-distance",
                "120",
                "--validate",
                "--seed",
            ])
            .arg(config.seed.to_string())
            .arg("--trip-attributes")
            .arg("type=\"mix\"")
            .arg("--additional-file")
            .arg(&vtypes),
    )?;
    let fcd = workdir.join("fcd.csv");
    let signals = workdir.join("tls-switches.xml");
    let signals_add = workdir.join("tls.add.xml");
    std::fs::write(&signals_add, super::signals::switch_states_xml(&signals)).map_err(io)?;
    let started = std::time::Instant::now();
    let mut cmd = sumo.command("sumo");
    cmd.arg("-n")
        .arg(net_path)
        .arg("-r")
        // The route file carries the vTypes (duarouter copies them in).
        .arg(&routes)
        .arg("-a")
        .arg(&signals_add)
        .args(["--begin", "0", "--end"])
        .arg(format!("{end_s}"))
        .args([
            "--step-length",
            "0.1",
            "--lateral-resolution",
            "0.8",
            "--seed",
        ])
        .arg(config.seed.to_string())
        .arg("--fcd-output")
        .arg(&fcd)
        .args(["--fcd-output.attributes", "x,y,angle,type,speed,lane"])
        .args([
            "--collision.check-junctions",
            "--collision.action",
            "warn",
            "--ignore-route-errors",
        ])
        .args([
            "--time-to-teleport",
            "120",
            "--no-warnings",
            "--duration-log.disable",
        ])
        .args(["--step-log.period", "100"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let program = "sumo".to_string();
    let mut child = cmd
        .spawn()
        .map_err(|source| InstallError::Spawn { program, source })?;
    let mut stdout = child.stdout.take().expect("piped");
    let mut pending = Vec::new();
    let mut buf = [0u8; 4096];
    // SUMO writes "Step #123.00" separated by carriage returns.
    while let Ok(n) = stdout.read(&mut buf) {
        if n == 0 {
            break;
        }
        pending.extend_from_slice(&buf[..n]);
        while let Some(i) = pending.iter().position(|&c| c == b'\r' || c == b'\n') {
            let line: Vec<u8> = pending.drain(..=i).collect();
            let text = String::from_utf8_lossy(&line);
            if let Some(t) = text
                .trim()
                .strip_prefix("Step #")
                .and_then(|r| r.split_whitespace().next())
            {
                if let Ok(t) = t.parse::<f64>() {
                    progress(t);
                }
            }
        }
    }
    let out = child
        .wait_with_output()
        .map_err(|source| InstallError::Spawn {
            program: "sumo".into(),
            source,
        })?;
    if !out.status.success() {
        return Err(InstallError::Failed {
            step: "sumo".into(),
            status: out.status.to_string(),
            stderr: String::from_utf8_lossy(&out.stderr)
                .lines()
                .rev()
                .take(8)
                .collect::<Vec<_>>()
                .join("\n"),
        });
    }
    Ok(Simulation {
        fcd,
        signals,
        rate,
        end_s,
        sumo_wall_s: started.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_network_parses_under_its_prefix_and_keeps_its_name() {
        let tables = [
            ("shipped", SHIPPED_NETS.iter().map(|n| n.0).collect::<Vec<_>>()),
            ("generated", GENERATED_NETS.iter().map(|n| n.0).collect()),
            ("resco", RESCO_NETS.iter().map(|n| n.0).collect()),
        ];
        for (prefix, names) in tables {
            for name in names {
                let source = NetSource::parse(&format!("{prefix}:{name}")).unwrap();
                assert!(!matches!(source, NetSource::File(_)), "{prefix}:{name}");
                assert_eq!(source.name(), name);
            }
        }
        assert_eq!(NetSource::parse("resco:cologne8").unwrap(), NetSource::Resco("cologne8"));
        let file = NetSource::parse("nets/cologne8.net.xml.gz").unwrap();
        assert_eq!(file, NetSource::File("nets/cologne8.net.xml.gz".into()));
        assert_eq!(file.name(), "cologne8");
    }

    #[test]
    fn an_unknown_name_is_an_error_that_lists_the_known_ones() {
        let err = NetSource::parse("resco:cologne2").unwrap_err();
        assert!(err.contains("unknown RESCO network \"cologne2\""), "{err}");
        assert!(err.contains("cologne1, cologne3, cologne8, ingolstadt21"), "{err}");
        let err = NetSource::parse("shipped:paris").unwrap_err();
        assert!(err.contains("unknown shipped network") && err.contains("braunschweig"), "{err}");
        assert!(NetSource::parse("generated:maze").unwrap_err().contains("grid-tls"));
    }
}
