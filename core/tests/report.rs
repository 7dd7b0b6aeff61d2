//! Reports: SVGs are XML carrying their titles and axis labels, PNGs decode at the stated
//! size, table numbers equal the results they came from, and two runs give identical files.

use std::path::Path;

use uapa_core::report::{self, build, Format};
use uapa_core::run::experiment::{run_experiment, ExperimentConfig};
use uapa_core::run::tables::mean_std;

fn quick_experiment(dir: &Path) {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../presets/quick.toml"),
    )
    .unwrap();
    let text = format!("methods = [\"diff-uapa\", \"diff-cpl\"]\nseeds = [42, 43]\n{base}");
    let cfg: ExperimentConfig = toml::from_str(&text).unwrap();
    run_experiment(&cfg, dir, &mut |_| {}).unwrap();
}

fn svg_texts(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut r = quick_xml::Reader::from_str(&text);
    let mut out = Vec::new();
    let mut cur: Option<String> = None;
    loop {
        match r.read_event() {
            Ok(quick_xml::events::Event::Start(e)) if e.name().as_ref() == b"text" => {
                cur = Some(String::new())
            }
            Ok(quick_xml::events::Event::End(e)) if e.name().as_ref() == b"text" => {
                out.push(cur.take().unwrap_or_default().trim().to_string());
            }
            Ok(quick_xml::events::Event::Text(t)) => {
                if let Some(c) = cur.as_mut() {
                    c.push_str(&t.decode().unwrap());
                }
            }
            Ok(quick_xml::events::Event::GeneralRef(g)) => {
                if let Some(c) = cur.as_mut() {
                    let name: &[u8] = &g;
                    c.push(match name {
                        b"apos" => '\'',
                        b"amp" => '&',
                        b"lt" => '<',
                        b"gt" => '>',
                        b"quot" => '"',
                        other => panic!("unexpected entity {other:?}"),
                    });
                }
            }
            Ok(quick_xml::events::Event::Eof) => break,
            Err(e) => panic!("{}: not XML: {e}", path.display()),
            _ => {}
        }
    }
    out
}

fn png_size(path: &Path) -> (u32, u32) {
    let d = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut r = d.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    (info.width, info.height)
}

/// The last value of `key` (a per-round list) in a cell's `results.json`.
fn final_value(exp: &Path, method: &str, seed: u64, key: &str) -> f64 {
    let p = exp.join(format!(
        "cells/{method}-reversal_0.2_0.5-s{seed}/results.json"
    ));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap();
    v[key].as_array().unwrap().last().unwrap().as_f64().unwrap()
}

#[test]
fn experiment_and_run_reports_are_valid_exact_and_deterministic() {
    if let Err(e) = uapa_core::report::font::locate() {
        println!("SKIP: {e}");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let exp = dir.path().join("exp");
    quick_experiment(&exp);
    for (input, want_figs) in [
        (
            exp.clone(),
            vec!["method_comparison", "return_per_round", "training_curves"],
        ),
        (
            exp.join("cells/diff-uapa-reversal_0.2_0.5-s42"),
            vec![
                "training_curves",
                "gradient_norms",
                "beta_pdfs",
                "regret_margins",
                "calibration",
                "mean_variance",
            ],
        ),
    ] {
        let kind = build::detect(&input).unwrap();
        let rep = build::build(&kind, None).unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        let files = report::write(&rep, &a, &[Format::Png, Format::Svg]).unwrap();
        report::write(
            &build::build(&kind, None).unwrap(),
            &b,
            &[Format::Png, Format::Svg],
        )
        .unwrap();
        for f in &files {
            let rel = f.strip_prefix(&a).unwrap();
            assert_eq!(
                std::fs::read(f).unwrap(),
                std::fs::read(b.join(rel)).unwrap(),
                "{} differs between runs",
                rel.display()
            );
        }
        for name in want_figs {
            let fig = rep
                .figures
                .iter()
                .find(|f| f.name == name)
                .unwrap_or_else(|| panic!("no figure {name}"));
            let texts = svg_texts(&a.join(format!("figures/{name}.svg")));
            for want in [&fig.title, &fig.x_label, &fig.y_label] {
                assert!(
                    texts.iter().any(|t| t == want),
                    "{name}.svg lacks `{want}` in {texts:?}"
                );
            }
            assert_eq!(
                png_size(&a.join(format!("figures/{name}.png"))),
                report::figure::SIZE
            );
        }
        let html = std::fs::read_to_string(a.join("index.html")).unwrap();
        assert!(
            html.contains("<svg") && !html.contains("<img"),
            "index.html embeds its figures"
        );
        let prov: serde_json::Value =
            serde_json::from_slice(&std::fs::read(a.join("provenance.json")).unwrap()).unwrap();
        assert!(prov["inputs"]
            .as_array()
            .unwrap()
            .iter()
            .all(|x| x[1].as_str().unwrap().len() == 64));
        std::fs::remove_dir_all(&a).unwrap();
        std::fs::remove_dir_all(&b).unwrap();
    }
    // The run report's round instruments are the run's quality.json files, one row a round.
    let cell = exp.join("cells/diff-uapa-reversal_0.2_0.5-s42");
    let rep = build::build(&build::detect(&cell).unwrap(), None).unwrap();
    let t = rep
        .tables
        .iter()
        .find(|t| t.name == "round_instruments")
        .expect("a round_instruments table");
    for (r, row) in t.rows.iter().enumerate() {
        let q: serde_json::Value = serde_json::from_slice(
            &std::fs::read(cell.join(format!("rounds/r{r}/quality.json"))).unwrap(),
        )
        .unwrap();
        let flip = q["flip_rate"].as_f64().expect("generated data has rewards");
        // Labels of 2 groups with 20 % of pairs reversed at rate 0.5: some, not most, wrong.
        assert!((0.0..0.5).contains(&flip), "round {r}: flip rate {flip}");
        assert_eq!(
            row[1],
            uapa_core::report::table::Cell::Text(format!("{:.1}", 100.0 * flip))
        );
        assert!(q["prior_strength_mean"].as_f64().unwrap() > 0.0);
    }
    assert!(!t.rows.is_empty());
    // The experiment's table equals the cells' results, computed here independently.
    let rep = build::build(&build::detect(&exp).unwrap(), None).unwrap();
    let out = dir.path().join("t");
    report::write(&rep, &out, &[Format::Svg]).unwrap();
    let md = std::fs::read_to_string(out.join("tables/normalised.md")).unwrap();
    for m in ["diff-uapa", "diff-cpl"] {
        let xs: Vec<f64> = [42, 43]
            .iter()
            .map(|&s| final_value(&exp, m, s, "normalised"))
            .collect();
        let (mean, sd) = mean_std(&xs);
        let want = format!("{mean:.1} ± {sd:.1}");
        let row = md
            .lines()
            .find(|l| l.starts_with(&format!("| {m} |")))
            .unwrap();
        assert!(row.contains(&want), "{row} lacks {want}");
    }
    // The paired difference Diff-UAPA − Diff-CPL in return, from the cells' results.
    let final_return = |m: &str, s: u64| final_value(&exp, m, s, "returns");
    let d: Vec<f64> = [42, 43]
        .iter()
        .map(|&s| final_return("diff-uapa", s) - final_return("diff-cpl", s))
        .collect();
    let t = rep
        .tables
        .iter()
        .find(|t| t.name == "differences_cpl")
        .expect("a differences_cpl table");
    let want = format!("{:+.1}", (d[0] + d[1]) / 2.0);
    assert_eq!(t.rows[0][2], uapa_core::report::table::Cell::Text(want));
    for name in ["differences_reference", "instruments"] {
        assert!(rep.tables.iter().any(|t| t.name == name), "no {name} table");
    }
    let tex = std::fs::read_to_string(out.join("tables/normalised.tex")).unwrap();
    assert!(
        tex.contains("\\toprule") && tex.contains("\\textbf{"),
        "{tex}"
    );
    // The run report heads its score by the task's kind: a D4RL normalised score for
    // locomotion, a success rate for manipulation (results with `success`).
    let header = |cell: &Path| {
        let rep = build::build(&build::detect(cell).unwrap(), None).unwrap();
        rep.tables
            .iter()
            .find(|t| t.name == "rounds")
            .expect("a rounds table")
            .header
            .clone()
    };
    assert_eq!(header(&cell)[2], "normalised");
    let path = cell.join("results.json");
    let mut res: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let n = res["normalised"].as_array().unwrap().len();
    res["success"] = serde_json::json!(vec![0.5; n]);
    std::fs::write(&path, serde_json::to_vec(&res).unwrap()).unwrap();
    assert_eq!(header(&cell)[2], "success %");
}
