//! The `prospect` binary as a user runs it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// An argument of `prospect`: a string or a path.
type Arg<'a> = &'a dyn AsRef<std::ffi::OsStr>;

fn prospect(args: &[Arg]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_prospect"));
    for a in args {
        cmd.arg(a);
    }
    cmd.output().expect("the prospect binary runs")
}

/// `prospect` with a test's arguments followed by one call's own.
#[cfg(feature = "model")]
fn prospect_with(args: &[Arg], extra: &[Arg]) -> Output {
    prospect(&[args, extra].concat())
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "prospect failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn demo_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/demo")
}

fn first_demo() -> PathBuf {
    let mut files: Vec<PathBuf> = std::fs::read_dir(demo_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    files.remove(0)
}

#[test]
fn json_to_shard_and_back_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let json = first_demo();
    let shard = dir.path().join("one.shard");
    let back = dir.path().join("back");
    ok(&prospect(&[&"convert", &json, &shard]));
    ok(&prospect(&[&"convert", &shard, &back]));
    let name = json.file_name().unwrap();
    assert_eq!(
        std::fs::read(&json).unwrap(),
        std::fs::read(back.join(name)).unwrap()
    );
}

#[test]
fn info_summarises_files_shards_and_directories() {
    let dir = tempfile::tempdir().unwrap();
    let text = ok(&prospect(&[&"info", &first_demo()]));
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(first_demo()).unwrap()).unwrap();
    let a = json["interactive_pair"][0].as_i64().unwrap();
    assert!(text.contains(&format!("A = track {a} ")), "{text}");
    assert!(text.contains("91 steps"), "{text}");

    let listing = ok(&prospect(&[&"info", &demo_dir()]));
    let count = std::fs::read_dir(demo_dir()).unwrap().count();
    assert!(
        listing.contains(&format!("{count} scenario JSON files")),
        "{listing}"
    );

    let shard = dir.path().join("demo.shard");
    ok(&prospect(&[&"convert", &demo_dir(), &shard]));
    let summary = ok(&prospect(&[&"info", &shard]));
    assert!(summary.contains(&format!("{count} scenarios")), "{summary}");
}

#[test]
fn render_writes_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("x.png");
    ok(&prospect(&[
        &"render",
        &first_demo(),
        &"-o",
        &png,
        &"--width",
        &"400",
        &"--height",
        &"300",
    ]));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR width and height at 2x scale.
    assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 800);
    assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 600);

    let svg = dir.path().join("x.svg");
    ok(&prospect(&[
        &"render",
        &demo_dir(),
        &"--index",
        &"2",
        &"-o",
        &svg,
    ]));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.contains("Agent B ground truth"));

    let out = prospect(&[&"render", &demo_dir(), &"--index", &"9999", &"-o", &svg]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("out of range"));
}

#[test]
fn bad_input_is_a_readable_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    let mut value: serde_json::Value =
        serde_json::from_slice(&std::fs::read(first_demo()).unwrap()).unwrap();
    value["interactive_pair"][0] = serde_json::json!(31337);
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, value.to_string()).unwrap();
    for args in [vec!["info"], vec!["render", "-o", "/dev/null.png"]] {
        let mut all: Vec<Arg> = args.iter().map(|a| a as Arg).collect();
        all.insert(1, &bad);
        let out = prospect(&all);
        assert_eq!(out.status.code(), Some(1));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("interactive_pair: track 31337 does not exist"),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    let out = prospect(&[&"info", &dir.path().join("missing.json")]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("no such file"));
}

#[test]
fn synthetic_scenes_are_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a");
    let b = dir.path().join("b.shard");
    for out in [&a, &b] {
        ok(&prospect(&[
            &"synthetic",
            &"--count",
            &"3",
            &"--first-seed",
            &"5",
            &"--out",
            out,
        ]));
    }
    let back = dir.path().join("back");
    ok(&prospect(&[&"convert", &b, &back]));
    for entry in std::fs::read_dir(&a).unwrap() {
        let p = entry.unwrap().path();
        assert_eq!(
            std::fs::read(&p).unwrap(),
            std::fs::read(back.join(p.file_name().unwrap())).unwrap()
        );
    }
}

fn test_shard() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/test/sumo-berlin-test-200.shard")
}

#[test]
fn predict_then_eval_with_intervals_as_json() {
    let dir = tempfile::tempdir().unwrap();
    let preds = dir.path().join("cv.jsonl");
    ok(&prospect(&[
        &"predict",
        &test_shard(),
        &"--model",
        &"constant-velocity",
        &"--out",
        &preds,
    ]));
    let lines = std::fs::read_to_string(&preds).unwrap();
    assert_eq!(lines.lines().count(), 200);
    let first: serde_json::Value = serde_json::from_str(lines.lines().next().unwrap()).unwrap();
    assert_eq!(
        first["pairs"][0]["trajectories"][0]
            .as_array()
            .unwrap()
            .len(),
        80
    );

    let spec = format!("cv-copy={}", preds.display());
    let out = ok(&prospect(&[
        &"eval",
        &"--data",
        &test_shard(),
        &"--predictions",
        &spec,
        &"--ci",
        &"cv-copy-constant_velocity",
        &"--resamples",
        &"100",
        &"--json",
    ]));
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    for method in ["constant_velocity", "cv-copy"] {
        for horizon in ["3", "5", "8", "mean"] {
            for metric in ["minADE", "minFDE", "miss_rate", "overlap_rate", "mAP"] {
                assert!(
                    report[method][horizon][metric].is_number(),
                    "{method} {horizon} {metric}"
                );
            }
        }
        assert!(report[method]["by_type"]["VEHICLE"]["8"]["minFDE"].is_number());
    }
    assert_eq!(
        report["constant_velocity"]["8"], report["cv-copy"]["8"],
        "the same predictions score the same"
    );
    // Straight lines at constant speed have no jerk; SUMO's drivers do.
    assert!(report["constant_velocity"]["jerk_p95"].as_f64().unwrap() < 1e-6);
    assert!(report["truth_jerk_p95"].as_f64().unwrap() > 0.5, "{}", report["truth_jerk_p95"]);
    let apart = report["constant_velocity"]["self_overlap_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&apart), "{apart}");
    // Identical methods: the paired interval is exactly zero.
    assert_eq!(
        report["ci"]["cv-copy-constant_velocity"]["8"]["minFDE"],
        serde_json::json!([0.0, 0.0])
    );

    let table = ok(&prospect(&[&"eval", &"--data", &test_shard()]));
    assert!(
        table.contains("constant_velocity") && table.contains("8 s") && table.contains("mean"),
        "{table}"
    );
}

#[test]
fn the_kinematic_baseline_predicts_and_scores_beside_constant_velocity() {
    let dir = tempfile::tempdir().unwrap();
    let preds = dir.path().join("kinematic.jsonl");
    ok(&prospect(&[
        &"predict",
        &test_shard(),
        &"--model",
        &"kinematic",
        &"--candidates",
        &"--out",
        &preds,
    ]));
    let lines = std::fs::read_to_string(&preds).unwrap();
    assert_eq!(lines.lines().count(), 200);
    let first: serde_json::Value = serde_json::from_str(lines.lines().next().unwrap()).unwrap();
    assert_eq!(first["pairs"].as_array().unwrap().len(), 6);
    assert_eq!(first["candidates"][0]["probs"].as_array().unwrap().len(), 6);
    let spec = format!("from-file={}", preds.display());
    let out = ok(&prospect(&[
        &"eval",
        &"--data",
        &test_shard(),
        &"--model",
        &"kinematic",
        &"--predictions",
        &spec,
        &"--by-network",
        &"--json",
    ]));
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(report["kinematic"]["8"], report["from-file"]["8"]);
    // One network in the shard: its own scores are the whole set's.
    let networks = report["by_network"].as_object().unwrap();
    assert_eq!(networks.len(), 1, "{:?}", networks.keys());
    let (_, only) = networks.iter().next().unwrap();
    assert_eq!(only["kinematic"]["8"], report["kinematic"]["8"]);
    let fde = |m: &str| report[m]["8"]["minFDE"].as_f64().unwrap();
    assert!(
        fde("kinematic") < fde("constant_velocity"),
        "six lane-following modes beat one straight line: {} vs {}",
        fde("kinematic"),
        fde("constant_velocity")
    );
}

#[test]
fn eval_errors_are_readable() {
    let dir = tempfile::tempdir().unwrap();
    let preds = dir.path().join("few.jsonl");
    ok(&prospect(&[
        &"predict",
        &demo_dir(),
        &"--model",
        &"constant-velocity",
        &"--out",
        &preds,
    ]));
    let spec = format!("few={}", preds.display());
    let out = prospect(&[&"eval", &"--data", &test_shard(), &"--predictions", &spec]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("few: no prediction for scenario"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // A scenario without a future can be predicted but not evaluated.
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(first_demo()).unwrap()).unwrap();
    json["has_future"] = serde_json::json!(false);
    for t in json["tracks"].as_array_mut().unwrap() {
        for field in ["x", "y", "heading", "vx", "vy", "length", "width", "valid"] {
            t[field].as_array_mut().unwrap().truncate(11);
        }
    }
    // Signal states are per step too: a history-only scene holds those of its 11 steps.
    if let Some(lights) = json["map"]["traffic_lights"].as_array_mut() {
        lights.truncate(11);
    }
    let history = dir.path().join("history.json");
    std::fs::write(&history, json.to_string()).unwrap();
    ok(&prospect(&[
        &"predict",
        &history,
        &"--model",
        &"constant-velocity",
        &"--out",
        &preds,
    ]));
    let out = prospect(&[&"eval", &"--data", &history]);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("has no future"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = prospect(&[
        &"predict",
        &history,
        &"--model",
        &"prospectnet.safetensors",
        &"--out",
        &preds,
    ]);
    assert!(!out.status.success());
}

#[test]
fn womd_tfrecords_import_and_feed_every_command() {
    let dir = tempfile::tempdir().unwrap();
    let womd = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/tests/fixtures/womd");
    let interactive = womd.join("official-interactive.tfrecord");
    let out = dir.path().join("imported");
    let text = ok(&prospect(&[
        &"import-womd",
        &interactive,
        &"--out",
        &out,
        &"--shard-size",
        &"1",
    ]));
    assert!(
        text.contains("imported 2 scenarios") && text.contains("6 polygons"),
        "{text}"
    );
    let ds = prospect_data_manifest(&out);
    assert_eq!(ds["splits"]["val"]["scenarios"], 2);
    assert_eq!(
        ds["splits"]["val"]["shards"].as_array().unwrap().len(),
        2,
        "one shard per scenario with --shard-size 1"
    );
    // Importing again replaces, not duplicates.
    ok(&prospect(&[&"import-womd", &interactive, &"--out", &out]));
    assert_eq!(
        prospect_data_manifest(&out)["splits"]["val"]["scenarios"],
        2
    );

    assert!(ok(&prospect(&[&"info", &interactive])).contains("2 scenarios"));
    let png = dir.path().join("w.png");
    ok(&prospect(&[
        &"render",
        &interactive,
        &"--index",
        &"1",
        &"-o",
        &png,
    ]));
    let report = ok(&prospect(&[&"eval", &"--data", &interactive, &"--json"]));
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert!(report["constant_velocity"]["8"]["minFDE"].is_number());

    let test = womd.join("official-test.tfrecord-00000-of-00001");
    let sub = dir.path().join("sub.bin");
    ok(&prospect(&[
        &"predict",
        &test,
        &"--model",
        &"constant-velocity",
        &"--format",
        &"womd-submission",
        &"--account-name",
        &"prospect@example.org",
        &"--method-name",
        &"prospectnet-cv",
        &"--author",
        &"A. Author",
        &"--author",
        &"B. Author",
        &"--affiliation",
        &"ProspectNet",
        &"--description",
        &"constant velocity",
        &"--num-model-parameters",
        &"0",
        &"--out",
        &sub,
    ]));
    assert_eq!(
        std::fs::read(&sub).unwrap(),
        std::fs::read(womd.join("submission.bin")).unwrap(),
        "the documented command makes the committed submission"
    );
    let out = prospect(&[&"eval", &"--data", &test]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("has no future"));
}

fn prospect_data_manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

#[test]
fn targets_prints_the_bmd_table() {
    let text = ok(&prospect(&[&"targets", &"--data", &test_shard(), &"--model", &"kinematic"]));
    assert!(
        text.contains("best-mode displacement (m) over 200 scenarios"),
        "{text}"
    );
    // One row per parameter set, each with a finite mean BMD for both agents.
    let rows: Vec<&str> = text.lines().filter(|l| l.starts_with('#')).collect();
    assert_eq!(rows.len(), 8, "{text}");
    for row in rows {
        let cells: Vec<&str> = row.split_whitespace().collect();
        let numbers: Vec<f64> = cells
            .iter()
            .rev()
            .take(8)
            .filter_map(|c| c.parse().ok())
            .collect();
        assert_eq!(numbers.len(), 8, "{row}");
        assert!(numbers.iter().all(|v| v.is_finite() && *v >= 0.0), "{row}");
    }
    // The coverage of the road ahead under the default cap and under a smaller one: the
    // larger cap keeps every polyline the smaller one keeps, so it covers no fewer.
    let route_first = |text: &str| -> f64 {
        let line = text.lines().find(|l| l.contains("RouteFirst, lanes every 2 m")).expect("the route-first line");
        line.split(": ").nth(1).and_then(|rest| rest.split('%').next()).and_then(|v| v.parse().ok()).expect(line)
    };
    let smaller = ok(&prospect(&[&"targets", &"--data", &test_shard(), &"--max-polylines", &"64"]));
    assert!(smaller.contains("(64 polylines, RouteFirst"), "{smaller}");
    assert!(text.contains("(128 polylines, RouteFirst"), "{text}");
    assert!(route_first(&text) >= route_first(&smaller), "{text}\n{smaller}");
    // The own lane's table: one row per class of future, every agent of the 200 pairs
    // with a future in one of them; the lanes the own lane leads to are among the
    // reachable ones, so they hold the truth's target no more often.
    let own: Vec<Vec<&str>> = text
        .lines()
        .skip_while(|l| !l.starts_with("the agent's own lane"))
        .take_while(|l| !l.starts_with("a junction ahead"))
        .filter(|l| ["stays stopped", "starts", "stops", "turns", "straight on"].iter().any(|c| l.starts_with(c)))
        .map(|l| l.split("  ").map(str::trim).filter(|c| !c.is_empty()).collect())
        .collect();
    assert_eq!(own.len(), 5, "{text}");
    let percent = |c: &str| -> f64 { c.trim_end_matches('%').parse().expect(c) };
    let agents: usize = own.iter().map(|r| r[1].parse::<usize>().expect(r[1])).sum();
    assert!(agents > 300 && agents <= 400, "{text}");
    for row in &own {
        let (reachable, on_own, share) = (percent(row[2]), percent(row[3]), percent(row[4]));
        assert!(on_own <= reachable && reachable <= 100.0 && (0.0..=100.0).contains(&share), "{row:?}");
    }
    assert!(own.iter().any(|r| percent(r[3]) > 0.0), "{text}");
    // The turn cues: of the agents with a junction ahead, those that turn and those that
    // go straight on; a row per cue, the regression's and the model's, each AUC in
    // [0, 1] with a positive interval; the same rows for the side of the turn.
    let count_after = |prefix: &str| -> usize {
        let line = text.lines().find(|l| l.starts_with(prefix)).expect(prefix);
        line[prefix.len()..].split_whitespace().next().and_then(|n| n.parse().ok()).expect(line)
    };
    let (turning, left) = (count_after("a junction ahead on the own lane: "), count_after("of those that turn, "));
    assert!(turning > 0 && left <= turning, "{text}");
    // The turnaround's question asks about those too that stop on the way, with three
    // cues more.
    let after_of = |prefix: &str, word: &str| -> usize {
        let line = text.lines().find(|l| l.starts_with(prefix)).expect(prefix);
        let words: Vec<&str> = line.split_whitespace().collect();
        let at = words.iter().position(|w| *w == word).expect(line);
        words[at - 1].parse().expect(line)
    };
    let (asked, around) = (count_after("of the "), after_of("of the ", "turn"));
    assert!(asked >= turning && around > 0 && around < asked, "{text}");
    for (heading, cues) in [("AUC (turns high)", 13), ("AUC (left turns high)", 13), ("AUC (turnarounds high)", 16)] {
        let rows: Vec<&str> = text
            .lines()
            .skip_while(|l| !(l.starts_with("cue") && l.contains(heading)))
            .skip(2)
            .take_while(|l| !l.is_empty() && !l.starts_with("of ") && !l.starts_with("each model's"))
            .collect();
        assert_eq!(rows.len(), cues + 2, "{heading}: {text}");
        assert!(rows[cues].starts_with("logistic regression on all (five folds by scenario)"), "{text}");
        assert!(rows[cues + 1].starts_with("kinematic: its N candidates'"), "{text}");
        for row in rows {
            let cells: Vec<f64> = row.split_whitespace().rev().take(2).map(|c| c.parse().expect(row)).collect();
            let (interval, auc) = (cells[0], cells[1]);
            assert!((0.0..=1.0).contains(&auc) && interval > 0.0, "{row}");
        }
    }
    // The kinematic baseline's candidates by the truth's branch: a row per branch whose
    // agents add up to those with a junction ahead, each share and rank in [0, 1].
    let branches: Vec<Vec<&str>> = text
        .lines()
        .skip_while(|l| !l.starts_with("each model's N candidates by branch"))
        .take_while(|l| !l.starts_with("… and by who"))
        .filter(|l| l.starts_with("kinematic"))
        .map(|l| l.split("  ").map(str::trim).filter(|c| !c.is_empty()).collect())
        .collect();
    assert_eq!(branches.len(), 3, "{text}");
    let straight: usize = text
        .lines()
        .find_map(|l| l.split(" agents turn at it, ").nth(1))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .expect("the straight-on count");
    assert_eq!(branches.iter().map(|r| r[2].parse::<usize>().expect(r[2])).sum::<usize>(), turning + straight, "{text}");
    for row in &branches {
        for cell in [row[3], row[4]] {
            assert!(cell == "–" || (0.0..=1.0).contains(&cell.parse::<f64>().expect(cell)), "{row:?}");
        }
    }
    // Who goes first (a row per class and order, the agents adding up) and how fast
    // they go: a row per class, its agents those of the branches.
    let orders: Vec<usize> = text
        .lines()
        .skip_while(|l| !l.starts_with("… and by who of the pair gets first"))
        .filter(|l| l.starts_with("kinematic"))
        .map(|l| l.split("  ").map(str::trim).filter(|c| !c.is_empty()).nth(3).and_then(|n| n.parse().ok()).expect(l))
        .collect();
    assert_eq!((orders.len(), orders.iter().sum::<usize>()), (6, turning + straight), "{text}");
    let speeds: Vec<Vec<&str>> = text
        .lines()
        .skip_while(|l| !l.starts_with("how fast they go through it"))
        .filter(|l| l.starts_with("turns ") || l.starts_with("straight on "))
        .map(|l| l.split("  ").map(str::trim).filter(|c| !c.is_empty()).collect())
        .collect();
    assert_eq!(speeds.len(), 2, "{text}");
    assert_eq!(speeds[0][1].parse::<usize>().unwrap() + speeds[1][1].parse::<usize>().unwrap(), turning + straight);
    for row in &speeds {
        let on_path: usize = row[2].parse().expect(row[2]);
        assert!(on_path <= row[1].parse().unwrap(), "{row:?}");
        let speed_now: f64 = row[3].parse().expect(row[3]);
        assert!(speed_now > 0.5, "{row:?}");
        // The endpoint's route time: within the horizon's reach at the lanes' limits.
        let route_time: f64 = row[8].parse().expect(row[8]);
        assert!(route_time > 1.0 && route_time < 16.0, "{row:?}");
    }
    let refused = prospect(&[&"targets", &"--data", &test_shard(), &"--max-polylines", &"0"]);
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--max-polylines 0"));
}

#[cfg(feature = "model")]
#[test]
fn shipped_weights_predict_evaluate_render_and_refuse_the_wrong_mode() {
    let dir = tempfile::tempdir().unwrap();
    let weights = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../weights");
    let (joint, marginal) = (weights.join("joint.safetensors"), weights.join("marginal.safetensors"));
    let preds = dir.path().join("joint.jsonl");
    ok(&prospect(&[&"predict", &demo_dir(), &"--model", &joint, &"--out", &preds]));
    let text = std::fs::read_to_string(&preds).unwrap();
    assert_eq!(text.lines().count(), 20);
    for line in text.lines() {
        let record: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(record["pairs"].as_array().unwrap().len(), 6);
    }
    // The joint file also serves the marginal product.
    let marginal_preds = dir.path().join("marginal.jsonl");
    ok(&prospect(&[
        &"predict", &demo_dir(), &"--model", &joint, &"--mode", &"marginal", &"--out", &marginal_preds,
    ]));
    // A marginal file cannot run the joint stage.
    let out = prospect(&[&"predict", &demo_dir(), &"--model", &marginal, &"--mode", &"joint", &"--out", &preds]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("needs a joint model"));
    // Not a weights file.
    let out = prospect(&[&"predict", &demo_dir(), &"--model", &first_demo(), &"--out", &preds]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not a safetensors file"));
    // eval runs the model itself.
    let report = ok(&prospect(&[
        &"eval", &"--data", &demo_dir(), &"--model", &format!("joint={}", joint.display()), &"--json",
    ]));
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert!(report["joint"]["8"]["minFDE"].as_f64().unwrap() > 0.0);
    // info and render.
    let info = ok(&prospect(&[&"info", &"--model", &joint]));
    assert!(info.contains("total") && info.contains("parameters (joint stage)"), "{info}");
    let picture = dir.path().join("panels.svg");
    ok(&prospect(&[
        &"render", &demo_dir(), &"--index", &"0", &"-o", &picture,
        &"--predictions", &format!("Marginal={}", marginal_preds.display()),
        &"--predictions", &format!("Joint={}", preds.display()),
    ]));
    let svg = std::fs::read_to_string(&picture).unwrap();
    assert!(svg.contains("Marginal (6 pairs)") && svg.contains("Joint (6 pairs)"));
}

#[test]
fn confidence_rules_rescore_the_same_pairs() {
    let dir = tempfile::tempdir().unwrap();
    let joint = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../weights/joint.safetensors");
    let predict = |rule: &str| -> Vec<serde_json::Value> {
        let out = dir.path().join(format!("{rule}.jsonl"));
        ok(&prospect(&[&"predict", &demo_dir(), &"--model", &joint, &"--confidence", &rule, &"--out", &out]));
        std::fs::read_to_string(&out).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect()
    };
    let (probability, hit, first) = (predict("probability"), predict("hit"), predict("first-hit"));
    let scores = |r: &serde_json::Value| -> Vec<f64> {
        r["pairs"].as_array().unwrap().iter().map(|p| p["score"].as_f64().unwrap()).collect()
    };
    // Each pair's score by its trajectories: the hit rules hand the same pairs out in
    // their own order, most confident first.
    let by_paths = |r: &serde_json::Value| -> std::collections::BTreeMap<String, f64> {
        let pairs = r["pairs"].as_array().unwrap();
        let scored: std::collections::BTreeMap<String, f64> =
            pairs.iter().map(|p| (p["trajectories"].to_string(), p["score"].as_f64().unwrap())).collect();
        assert_eq!(scored.len(), pairs.len(), "every pair once");
        scored
    };
    let mut rescored = 0;
    for ((p, h), f) in probability.iter().zip(&hit).zip(&first) {
        for r in [h, f] {
            assert!(scores(r).windows(2).all(|w| w[0] >= w[1]), "most confident first: {:?}", scores(r));
        }
        let (p, h, f) = (by_paths(p), by_paths(h), by_paths(f));
        assert!(p.keys().eq(h.keys()) && p.keys().eq(f.keys()), "the same pairs");
        assert!(f.values().sum::<f64>() <= 1.0 + 1e-5, "{f:?}");
        assert!(f.iter().all(|(k, f)| *f <= h[k] + 1e-7), "{f:?} {h:?}");
        rescored += usize::from(p != f);
    }
    assert!(rescored > 0, "the first-hit rule rescored no scenario");
    // The same rules by suffix in eval, beside each other.
    let report = ok(&prospect(&[
        &"eval", &"--data", &demo_dir(), &"--json",
        &"--model", &format!("p={}:probability", joint.display()),
        &"--model", &format!("f={}:joint:first-hit", joint.display()),
        &"--ci", &"f-p",
    ]));
    let report: serde_json::Value = serde_json::from_str(&report).unwrap();
    assert_eq!(report["p"]["8"]["minFDE"], report["f"]["8"]["minFDE"]);
    let out = prospect(&[&"predict", &demo_dir(), &"--model", &joint, &"--confidence", &"likely", &"--out", &dir.path().join("x")]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("first-hit"), "the choices are named");
}

#[cfg(feature = "model")]
#[test]
fn diagnose_reports_each_scorers_fit_and_the_best_pairs_rank() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out = ok(&prospect(&[
        &"diagnose",
        &"--data",
        &demo_dir(),
        &"--model",
        &format!("joint={}", root.join("weights/joint.safetensors").display()),
        &"--model",
        &format!("marginal={}", root.join("weights/marginal.safetensors").display()),
        &"--json",
        &"--by-network",
    ]));
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    // The demo scenes come from one network: its own diagnosis is the whole one.
    let networks = report["by_network"].as_object().unwrap();
    assert_eq!(networks.keys().collect::<Vec<_>>(), ["berlin"], "{networks:?}");
    for model in ["joint", "marginal"] {
        assert_eq!(networks["berlin"][model], report[model], "{model}");
    }
    let joint = &report["joint"];
    let fit = &joint["pair_scorer"];
    assert_eq!(fit["choices"], 256);
    assert_eq!(fit["samples"], 20);
    let (excess, uniform) = (fit["excess"].as_f64().unwrap(), fit["uniform_excess"].as_f64().unwrap());
    assert!(excess >= -1e-4 && uniform > 0.0, "{fit}");
    let median = joint["best_pair_rank_joint"]["median"].as_f64().unwrap();
    assert!((1.0..=256.0).contains(&median), "{median}");
    // The colliding pairs: shares, and the shipped demo candidates hold some.
    let collisions = &joint["collisions"];
    assert_eq!(collisions["pairs"], 20);
    for field in ["colliding", "target_mass", "joint_mass", "product_mass", "best_pair", "top_joint", "top_product"] {
        let share = collisions[field].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&share), "{field}: {collisions}");
    }
    assert!(collisions["colliding"].as_f64().unwrap() > 0.0, "{collisions}");
    assert!(report["marginal"]["collisions"].is_null(), "a marginal file scores no pairs");
    assert_eq!(report["joint"]["trajectory_scorer"]["samples"], 40);
    assert_eq!(report["joint"]["trajectory_scorer_first_pass"]["samples"], 40);
    assert!(report["marginal"]["trajectory_scorer_first_pass"].is_null(), "a marginal file has one pass");
    assert!(report["marginal"]["pair_scorer"].is_null(), "a marginal file has no pair scorer");
    for model in ["joint", "marginal"] {
        let c = &report[model]["best_candidate_rank"];
        assert_eq!((c["agents"].as_u64(), c["n"].as_u64()), (Some(40), Some(16)), "{model}: {c}");
        let (median, entropy) = (c["median"].as_f64().unwrap(), c["entropy"].as_f64().unwrap());
        assert!((1.0..=16.0).contains(&median) && (0.0..=16f64.ln() + 1e-6).contains(&entropy), "{model}: {c}");
        let cv = &report[model]["best_candidate_rank_constant_velocity"];
        assert_eq!((cv["agents"].as_u64(), cv["n"].as_u64()), (Some(40), Some(16)), "{model}: {cv}");
        assert!(cv["entropy"].is_null() && (1.0..=16.0).contains(&cv["mean"].as_f64().unwrap()), "{model}: {cv}");
    }
    let cv = &joint["best_pair_rank_constant_velocity"];
    assert_eq!((cv["pairs"].as_u64(), cv["n2"].as_u64()), (Some(20), Some(256)), "{cv}");
    // Per class of what the future does: the classes part the 40 agents, and each step
    // of the heads comes no nearer than the one before it can (the N candidates are
    // some of the M trajectories; the top M targets are some of the T).
    for model in ["joint", "marginal"] {
        let classes = report[model]["by_motion"].as_array().unwrap();
        let agents: u64 = classes.iter().map(|c| c["by_probability"]["agents"].as_u64().unwrap()).sum();
        let share: f64 = classes.iter().map(|c| c["share"].as_f64().unwrap()).sum();
        assert_eq!(agents, 40, "{model}: {classes:?}");
        assert!((share - 1.0).abs() < 1e-9, "{model}: {share}");
        for c in classes {
            let m = |field: &str| c[field].as_f64().unwrap();
            assert!(m("nearest_target") >= 0.0 && m("nearest_trajectory") <= m("best_candidate_fde") + 1e-4, "{model}: {c}");
            assert!((0.0..=1.0).contains(&m("nearest_target_reachable")), "{model}: {c}");
            assert!((1.0..=50.0).contains(&m("nearest_trajectory_rank")), "{model}: {c}");
            assert!((0.0..=1.0).contains(&m("nearest_trajectory_within_n")), "{model}: {c}");
            assert_eq!(c["nearest_spread_target"].as_array().unwrap().len(), 2, "{model}: {c}");
        }
    }
    assert!(report["marginal"]["best_pair_rank_constant_velocity"].is_null());
}

#[cfg(feature = "model")]
#[test]
fn train_names_its_stages_when_asked_for_another() {
    let dir = tempfile::tempdir().unwrap();
    let out = prospect(&[&"train", &"--data", &demo_dir(), &"--out", &dir.path(), &"--stage", &"joint-stage2"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--stage joint-stage2") && err.contains("marginal-stage1, joint, marginal, joint-no-candidates"), "{err}");
}

#[test]
fn soak_refuses_a_run_with_nothing_after_the_warm_up() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let weights = root.join("weights/joint.safetensors");
    let soak = |calls: &str, warmup: &str| {
        prospect(&[&"bench", &"soak", &"--model", &weights, &"--data", &demo_dir(), &"--calls", &calls, &"--warmup", &warmup])
    };
    let refused = soak("5", "100");
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("--calls 5 with --warmup 100") && err.contains("nothing would be measured"), "{err}");
    let out = ok(&soak("3", "1"));
    assert!(out.contains("3 calls on cpu"), "{out}");
}

#[cfg(feature = "model")]
#[test]
fn train_refuses_bad_loss_weights_and_temperatures_before_training() {
    let dir = tempfile::tempdir().unwrap();
    for (flag, value, expected) in [
        ("--score-weight", "-1", "--score-weight -1"),
        ("--pair-weight", "NaN", "--pair-weight NaN"),
        ("--pair-alpha", "0", "pair_alpha"),
        ("--max-polylines", "0", "max_polylines"),
        ("--pair-overlap-penalty", "-1", "pair_overlap_penalty"),
    ] {
        let out = prospect(&[&"train", &"--data", &demo_dir(), &"--out", &dir.path(), &flag, &value]);
        assert!(!out.status.success(), "{flag} {value} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expected), "{flag} {value}: {err}");
    }
    assert!(!dir.path().join("checkpoints").exists(), "nothing trained");
}

/// A dataset in `dir`/data of the first `train` demo scenarios and one validation scenario.
#[cfg(feature = "model")]
fn demo_dataset(dir: &Path, train: usize) -> PathBuf {
    use prospect_data::dataset::{Split, write_dataset};
    let scenarios = prospect_data::read_scenarios(&demo_dir()).unwrap();
    let data = dir.join("data");
    write_dataset(&data, &[(Split::Train, &scenarios[..train]), (Split::Val, &scenarios[train..train + 1])], 10, "test").unwrap();
    data
}

/// A run directory holding the shipped marginal stage, for the stages that start from it.
#[cfg(feature = "model")]
fn run_from_shipped_marginal_stage(out: &Path) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    std::fs::create_dir_all(out).unwrap();
    std::fs::copy(root.join("weights/marginal-stage1.safetensors"), out.join("marginal-stage1.safetensors")).unwrap();
    out.to_path_buf()
}

/// `--stop-after` ends each stage at that step with its checkpoint and without its
/// weights; the same command again finishes it, with the weights of a run without the
/// stop. A stage that starts from a stage stopped early waits for it.
#[cfg(feature = "model")]
#[test]
fn train_stopped_and_started_again_equals_a_run_without_the_stop() {
    let dir = tempfile::tempdir().unwrap();
    let data = demo_dataset(dir.path(), 3);
    let whole = run_from_shipped_marginal_stage(&dir.path().join("whole"));
    let stopped = run_from_shipped_marginal_stage(&dir.path().join("stopped"));
    let train = |out: &Path, extra: &[Arg]| {
        ok(&prospect_with(&[&"train", &"--data", &data, &"--out", &out, &"--stage", &"joint", &"--joint-steps", &"4", &"--batch", &"1", &"--eval-every", &"2"], extra))
    };
    train(&whole, &[]);
    let log = train(&stopped, &[&"--stop-after", &"3"]);
    assert!(log.contains("joint: stopped at step 3 of 4"), "{log}");
    assert!(!stopped.join("joint.safetensors").exists(), "a stage stopped early wrote its weights");
    train(&stopped, &[]);
    let joint = |out: &Path| std::fs::read(out.join("joint.safetensors")).unwrap();
    assert!(joint(&stopped) == joint(&whole), "the resumed run differs from the run without the stop");
    // A marginal stage stopped early: the stages from it do not start.
    let fresh = dir.path().join("fresh");
    let log = ok(&prospect(&[
        &"train", &"--data", &data, &"--out", &fresh, &"--marginal-steps", &"2", &"--joint-steps", &"1",
        &"--batch", &"1", &"--stop-after", &"1",
    ]));
    assert!(log.contains("marginal-stage1: stopped at step 1 of 2"), "{log}");
    assert!(log.contains("joint: starts from marginal-stage1, which stopped before its end"), "{log}");
    assert!(!fresh.join("joint.safetensors").exists() && !fresh.join("marginal-stage1.safetensors").exists());
}

/// A stage that starts from the marginal stage refuses a marginal-stage file of
/// another config (here: absolute sine terms for a `--motion-relative` run) and takes
/// one of the same.
#[cfg(feature = "model")]
#[test]
fn train_starts_only_from_a_marginal_stage_of_its_config() {
    let dir = tempfile::tempdir().unwrap();
    let data = demo_dataset(dir.path(), 2);
    let out = run_from_shipped_marginal_stage(&dir.path().join("run"));
    let run = |extra: &[Arg]| {
        prospect_with(&[&"train", &"--data", &data, &"--out", &out, &"--stage", &"joint", &"--joint-steps", &"1", &"--batch", &"1"], extra)
    };
    let refused = run(&[&"--motion-relative"]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("marginal-stage1.safetensors was trained with another config"), "{err}");
    assert!(!out.join("joint.safetensors").exists());
    // A joint-only setting (the pair target's overlap penalty) is no other config.
    ok(&run(&[&"--pair-overlap-penalty", &"2"]));
    assert!(out.join("joint.safetensors").exists());
}

/// Training takes the union of several datasets' train splits and validates on the
/// union of their val splits; datasets without a train split leave nothing to train on.
#[cfg(feature = "model")]
#[test]
fn train_takes_the_union_of_several_datasets() {
    use prospect_data::dataset::{Split, write_dataset};
    let dir = tempfile::tempdir().unwrap();
    let scenarios = prospect_data::read_scenarios(&demo_dir()).unwrap();
    let (first, second, val_only) = (dir.path().join("first"), dir.path().join("second"), dir.path().join("val-only"));
    write_dataset(&first, &[(Split::Train, &scenarios[..2]), (Split::Val, &scenarios[2..3])], 10, "test").unwrap();
    write_dataset(&second, &[(Split::Train, &scenarios[3..6])], 10, "test").unwrap();
    write_dataset(&val_only, &[(Split::Val, &scenarios[6..8])], 10, "test").unwrap();
    let out = dir.path().join("run");
    let train = |data: &[&std::path::Path]| {
        let mut args: Vec<Arg> =
            vec![&"train", &"--out", &out, &"--stage", &"marginal-stage1", &"--marginal-steps", &"1", &"--batch", &"1"];
        for d in data {
            args.push(&"--data");
            args.push(d);
        }
        prospect(&args)
    };
    let refused = train(&[&val_only]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("no training pairs") && err.contains("val-only"), "{err}");
    let log = ok(&train(&[&first, &second, &val_only]));
    assert!(log.contains("5 training pairs (5 with a future), 3 validation pairs"), "{log}");
    assert!(out.join("marginal-stage1.safetensors").exists());
}

/// A run whose features are computed batch by batch (`--train-features per-batch`)
/// trains the weights of a run holding every pair's features, bit for bit, in both
/// kinds of stage.
#[cfg(feature = "model")]
#[test]
fn train_features_per_batch_equal_held_features() {
    let dir = tempfile::tempdir().unwrap();
    let data = demo_dataset(dir.path(), 3);
    let held = run_from_shipped_marginal_stage(&dir.path().join("held"));
    let per_batch = run_from_shipped_marginal_stage(&dir.path().join("per-batch"));
    for (out, features) in [(&held, "held"), (&per_batch, "per-batch")] {
        for stage in ["joint", "marginal"] {
            ok(&prospect(&[
                &"train", &"--data", &data, &"--out", out, &"--stage", &stage, &"--joint-steps", &"3",
                &"--batch", &"1", &"--eval-every", &"3", &"--train-features", &features,
            ]));
        }
    }
    for stage in ["joint", "marginal"] {
        let weights = |out: &Path| std::fs::read(out.join(format!("{stage}.safetensors"))).unwrap();
        assert!(weights(&held) == weights(&per_batch), "{stage}: per-batch features differ from held");
    }
}

/// The stages trained side by side (`--side-by-side`, a thread each) are the stages
/// trained one per process with `--stage`: the same weights, bit for bit.
#[cfg(feature = "model")]
#[test]
fn train_side_by_side_equals_each_stage_alone() {
    let dir = tempfile::tempdir().unwrap();
    let data = demo_dataset(dir.path(), 3);
    let alone = run_from_shipped_marginal_stage(&dir.path().join("alone"));
    let side = run_from_shipped_marginal_stage(&dir.path().join("side"));
    let train = |out: &Path, extra: &[Arg]| {
        ok(&prospect_with(&[&"train", &"--data", &data, &"--out", &out, &"--joint-steps", &"2", &"--batch", &"1", &"--eval-every", &"1"], extra))
    };
    const FROM_MARGINAL: [&str; 3] = ["joint", "marginal", "joint-no-candidates"];
    for stage in FROM_MARGINAL {
        train(&alone, &[&"--stage", &stage]);
    }
    let log = train(&side, &[&"--side-by-side"]);
    for stage in FROM_MARGINAL {
        assert!(log.contains(&format!("{stage}: step      2  val 8 s")), "{stage}'s lines are named: {log}");
        let weights = |out: &Path| std::fs::read(out.join(format!("{stage}.safetensors"))).unwrap();
        assert!(weights(&alone) == weights(&side), "{stage}: side by side differs from alone");
    }
    // A joint block drawn from another seed is another model: the comparison can fail.
    let reseeded = run_from_shipped_marginal_stage(&dir.path().join("reseeded"));
    train(&reseeded, &[&"--stage", &"joint", &"--seed", &"1"]);
    let joint = |out: &Path| std::fs::read(out.join("joint.safetensors")).unwrap();
    assert!(joint(&reseeded) != joint(&alone));
}
