//! The committed notebooks carry their outputs (`make notebooks` writes them): every code cell
//! ran, none failed, and each study shows inline HTML tables and SVG figures.

use std::path::PathBuf;

fn notebooks() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../notebooks");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ipynb"))
        .collect();
    v.sort();
    v
}

#[test]
fn committed_notebooks_hold_their_outputs() {
    let nbs = notebooks();
    assert!(nbs.len() >= 3, "{nbs:?}");
    for p in nbs {
        let nb: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        assert_eq!(
            nb["metadata"]["kernelspec"]["name"],
            "uapa-rust",
            "{}",
            p.display()
        );
        let (mut html, mut svg) = (0, 0);
        for (i, c) in nb["cells"].as_array().unwrap().iter().enumerate() {
            if c["cell_type"] != "code" {
                continue;
            }
            let outs = c["outputs"].as_array().unwrap();
            assert!(
                !outs.is_empty(),
                "{} cell {i} has no output: run make notebooks",
                p.display()
            );
            for o in outs {
                assert_ne!(
                    o["output_type"],
                    "error",
                    "{} cell {i}: {}",
                    p.display(),
                    o["evalue"]
                );
                if let Some(d) = o.get("data") {
                    html += d.get("text/html").is_some() as usize;
                    svg += d.get("image/svg+xml").is_some() as usize;
                }
            }
        }
        assert!(
            html >= 1 && svg >= 1,
            "{}: {html} HTML and {svg} SVG outputs",
            p.display()
        );
    }
}
