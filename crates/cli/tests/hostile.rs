//! Hostile input at every file entry point of `prospect`: a directory of bad files
//! (made here from the shipped ones, each damaged one way) is fed to the commands that
//! read it. Each must exit with an error that says what is wrong — never a panic
//! (exit 101), a signal or a hang — within a few seconds; inputs that are odd but valid
//! (no lane in reach, agents kilometres apart, thousands of lanes and objects) predict.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn demo() -> Value {
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("data/demo")).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    serde_json::from_slice(&std::fs::read(&files[0]).unwrap()).unwrap()
}

struct Outcome {
    code: Option<i32>,
    stderr: String,
    took: Duration,
}

fn prospect(args: &[&str]) -> Outcome {
    let started = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_prospect")).args(args).current_dir(root()).output().unwrap();
    Outcome {
        code: out.status.code(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        took: started.elapsed(),
    }
}

/// The command fails the way a user should see: exit 1 (or 2 for clap's usage
/// errors), one readable line naming the problem, quickly.
fn refused(args: &[&str], expected: &str) {
    let o = prospect(args);
    let line = o.stderr.lines().find(|l| l.starts_with("error")).unwrap_or("").to_string();
    assert!(matches!(o.code, Some(1) | Some(2)), "prospect {args:?}: exit {:?} (101 is a panic, None a signal)\n{}", o.code, o.stderr);
    assert!(!o.stderr.contains("panicked"), "prospect {args:?} panicked:\n{}", o.stderr);
    assert!(line.contains(expected), "prospect {args:?}: expected {expected:?} in the error, got:\n{}", o.stderr);
    assert!(o.took < Duration::from_secs(10), "prospect {args:?} took {:?}", o.took);
}

fn accepted(args: &[&str]) {
    let o = prospect(args);
    assert_eq!(o.code, Some(0), "prospect {args:?}:\n{}", o.stderr);
    assert!(o.took < Duration::from_secs(30), "prospect {args:?} took {:?}", o.took);
}

/// `haystack` with the first `from` replaced by `to` (of the same length, so the
/// safetensors header offsets stay right).
fn replace_bytes(haystack: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
    assert_eq!(from.len(), to.len());
    let at = haystack
        .windows(from.len())
        .position(|w| w == from)
        .unwrap_or_else(|| panic!("{} is not in the file", String::from_utf8_lossy(from)));
    let mut out = haystack.to_vec();
    out[at..at + from.len()].copy_from_slice(to);
    out
}

fn write(dir: &Path, name: &str, bytes: impl AsRef<[u8]>) -> String {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path.display().to_string()
}

fn scenario_cases(dir: &Path) -> Vec<(String, &'static str)> {
    let good = demo();
    let mut cases = Vec::new();
    let mut case = |name: &str, value: String, expected: &'static str| cases.push((write(dir, name, value), expected));
    case("invalid.json", r#"{"format_version": 1"#.into(), "invalid scenario JSON");
    case("nested.json", format!("{}{}", "[".repeat(200_000), "]".repeat(200_000)), "invalid scenario JSON");
    case("binary.json", String::from_utf8_lossy(&[0xff, 0xfe, 0, 7, 200, 13]).into_owned(), "invalid scenario JSON");
    let mut v = good.clone();
    v["tracks"] = json!("a string");
    case("wrong-type.json", v.to_string(), "invalid scenario JSON");
    let mut v = good.clone();
    v.as_object_mut().unwrap().remove("map");
    case("missing-field.json", v.to_string(), "missing field `map`");
    let mut v = good.clone();
    v["tracks"][0]["x"][4] = json!(1e38);
    case("huge-coordinate.json", v.to_string(), "beyond the limit");
    let mut v = good.clone();
    v["tracks"][1]["vx"][20] = json!(1e6);
    case("huge-speed.json", v.to_string(), "beyond the limit");
    let mut v = good.clone();
    let p = v["map"]["lanes"][0]["points"][0].clone();
    let far = json!([p[0].as_f64().unwrap() + 90_000.0, p[1]]);
    v["map"]["lanes"][0]["points"].as_array_mut().unwrap().push(far);
    case("long-lane.json", v.to_string(), "m long");
    let mut v = good.clone();
    v["tracks"][0]["y"].as_array_mut().unwrap().truncate(50);
    case("step-count.json", v.to_string(), "has 50 steps");
    let mut v = good.clone();
    let first = v["tracks"][0].clone();
    v["tracks"].as_array_mut().unwrap().push(first);
    case("duplicate-track.json", v.to_string(), "appears more than once");
    let mut v = good.clone();
    let a = v["interactive_pair"][0].clone();
    for t in v["tracks"].as_array_mut().unwrap() {
        if t["id"] == a {
            t["valid"][10] = json!(false);
        }
    }
    case("pair-invalid-now.json", v.to_string(), "not valid at the current step");
    let mut v = good.clone();
    v["scenario_id"] = json!("x".repeat(100_000));
    case("huge-string.json", v.to_string(), "beyond the limit");
    cases
}

#[test]
fn bad_scenarios_are_refused_by_every_command_that_reads_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.jsonl").display().to_string();
    for (file, expected) in scenario_cases(dir.path()) {
        refused(&["info", &file], expected);
        refused(&["predict", &file, "--model", "weights/joint.safetensors", "--out", &out], expected);
        refused(&["render", &file, "-o", &dir.path().join("x.svg").display().to_string()], expected);
        refused(&["convert", &file, &dir.path().join("x.shard").display().to_string()], expected);
    }
}

#[test]
fn odd_but_valid_scenes_predict_within_the_caps() {
    let dir = tempfile::tempdir().unwrap();
    let good = demo();
    let out = dir.path().join("out.jsonl").display().to_string();
    let predict = |file: &str| accepted(&["predict", file, "--model", "weights/joint.safetensors", "--out", &out]);
    // No lane within reach: the map moved 20 km away.
    let mut v = good.clone();
    for lane in v["map"]["lanes"].as_array_mut().unwrap() {
        for p in lane["points"].as_array_mut().unwrap() {
            p[0] = json!(p[0].as_f64().unwrap() + 20_000.0);
        }
    }
    predict(&write(dir.path(), "no-lane.json", v.to_string()));
    // The pair kilometres apart.
    let mut v = good.clone();
    let b = v["interactive_pair"][1].clone();
    for t in v["tracks"].as_array_mut().unwrap() {
        if t["id"] == b {
            for x in t["x"].as_array_mut().unwrap() {
                *x = json!(x.as_f64().unwrap() + 5_000.0);
            }
        }
    }
    predict(&write(dir.path(), "far-apart.json", v.to_string()));
    // 10,000 lanes and 2,000 objects: the caps keep the nearest; the work stays bounded.
    let mut v = good.clone();
    let lane = v["map"]["lanes"][0].clone();
    let lanes: Vec<Value> = (0..10_000)
        .map(|i| {
            let mut l = lane.clone();
            l["id"] = json!(1_000_000 + i);
            for key in ["predecessors", "successors", "left_neighbors", "right_neighbors"] {
                l[key] = json!([]);
            }
            for p in l["points"].as_array_mut().unwrap() {
                p[1] = json!(p[1].as_f64().unwrap() + (i % 100) as f64 * 3.0);
            }
            l
        })
        .collect();
    v["map"]["lanes"].as_array_mut().unwrap().extend(lanes);
    let track = v["tracks"][2].clone();
    let tracks: Vec<Value> = (0..2_000)
        .map(|i| {
            let mut t = track.clone();
            t["id"] = json!(5_000_000 + i);
            for x in t["x"].as_array_mut().unwrap() {
                *x = json!(x.as_f64().unwrap() + (i % 50) as f64 * 6.0);
            }
            t
        })
        .collect();
    v["tracks"].as_array_mut().unwrap().extend(tracks);
    predict(&write(dir.path(), "crowded.json", v.to_string()));
}

#[test]
fn bad_weights_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let joint = std::fs::read(root().join("weights/joint.safetensors")).unwrap();
    let marginal = std::fs::read(root().join("weights/marginal.safetensors")).unwrap();
    let header = u64::from_le_bytes(joint[..8].try_into().unwrap()) as usize;
    let mut cases: Vec<(String, &str)> = Vec::new();
    cases.push((write(dir.path(), "truncated.safetensors", &joint[..1000]), "not a safetensors file"));
    cases.push((write(dir.path(), "empty.safetensors", []), "not a safetensors file"));
    let mut flipped = joint.clone();
    flipped[12] ^= 0x55;
    cases.push((write(dir.path(), "header-flip.safetensors", &flipped), "not a safetensors file"));
    let mut nan = joint.clone();
    let at = 8 + header + 400;
    nan[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    cases.push((write(dir.path(), "nan.safetensors", &nan), "non-finite value"));
    let patched = replace_bytes(&marginal, br#"\"stage\":\"marginal\""#, br#"\"stage\":\"joint\"   "#);
    cases.push((write(dir.path(), "mismatched.safetensors", patched), "missing tensors"));
    let current = format!(r#""prospectnet_format_version":"{}""#, prospect_core::model::config::WEIGHTS_FORMAT_VERSION);
    let versioned = replace_bytes(&joint, current.as_bytes(), br#""prospectnet_format_version":"7""#);
    cases.push((write(dir.path(), "version.safetensors", versioned), "format version 7"));
    let resized = replace_bytes(&joint, br#"\"hidden\":64"#, br#"\"hidden\":99"#);
    cases.push((write(dir.path(), "config.safetensors", resized), "has shape"));
    let scene = std::fs::read_dir(root().join("data/demo")).unwrap().next().unwrap().unwrap().path().display().to_string();
    let out = dir.path().join("out.jsonl").display().to_string();
    for (file, expected) in &cases {
        refused(&["info", "--model", file], expected);
        refused(&["predict", &scene, "--model", file, "--out", &out], expected);
        refused(&["bench", "forward", "--model", file, "--count", "1", "--repeat", "1"], expected);
    }
    refused(&["predict", &scene, "--model", "weights/marginal.safetensors", "--mode", "joint", "--out", &out], "needs a joint model");
}

#[test]
fn damaged_shards_and_tfrecords_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let shard = std::fs::read(root().join("data/test/sumo-berlin-test-200.shard")).unwrap();
    let truncated = write(dir.path(), "truncated.shard", &shard[..shard.len() / 3]);
    let mut flipped = shard.clone();
    let middle = flipped.len() / 2;
    flipped[middle] ^= 0xff;
    let flipped = write(dir.path(), "flipped.shard", &flipped);
    for file in [&truncated, &flipped] {
        refused(&["info", file], "");
        refused(&["predict", file, "--model", "weights/joint.safetensors", "--out", &dir.path().join("o.jsonl").display().to_string()], "");
    }
    let record = std::fs::read(root().join("crates/data/tests/fixtures/womd/official-interactive.tfrecord")).unwrap();
    let cut = write(dir.path(), "cut.tfrecord", &record[..record.len() - 7]);
    let mut crc = record.clone();
    crc[20] ^= 0x01;
    let crc = write(dir.path(), "crc.tfrecord", &crc);
    for file in [&cut, &crc] {
        refused(&["info", file], "");
    }
    // A dataset's split directory holds shards and no manifest: refused, not read as nothing.
    let split = dir.path().join("val");
    std::fs::create_dir(&split).unwrap();
    std::fs::write(split.join("a-00000.shard"), &shard).unwrap();
    let split = split.display().to_string();
    refused(&["predict", &split, "--model", "weights/joint.safetensors", "--out", &dir.path().join("o.jsonl").display().to_string()], "but 1 shard(s)");
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    refused(&["info", &empty.display().to_string()], "no scenario JSON files");
}

#[test]
fn bad_arguments_are_usage_errors() {
    refused(&["predict", "data/demo", "--model", "weights/joint.safetensors", "--out", "/dev/null", "--threads", "many"], "invalid value");
    refused(&["predict", "data/demo", "--model", "weights/joint.safetensors", "--out", "/dev/null", "--backend", "tpu"], "invalid value");
    refused(&["render", "data/demo", "-o", "/dev/null", "--index", "999"], "out of range");
    refused(&["bench", "forward", "--count", "0"], "no scenarios");
    refused(&["info", "no/such/file.json"], "");
}
