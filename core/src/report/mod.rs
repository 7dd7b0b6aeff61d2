//! Reports: paper-ready figures (PNG and SVG) and tables (Markdown and LaTeX booktabs) from
//! an alignment run, an experiment or a preference set, with everything needed to
//! reproduce them.
//!
//! Also here: the other surfaces results are shown on, `record` (rerun recordings, cargo
//! feature `rerun`) and [`display`] (inline display in notebooks). The top wing: it may
//! import every other; nothing imports it.
//!
//! Output folder (format version 1):
//!
//! | path | content |
//! |---|---|
//! | `figures/<name>.{png,svg}` | each figure in the requested formats |
//! | `tables/<name>.{md,tex}` | each table |
//! | `report.md` | figures, tables and provenance for Markdown readers |
//! | `index.html` | the same, self-contained (SVGs inline) |
//! | `provenance.json` | inputs with their sha256, git revision, seeds, crate versions, config |
//!
//! Output is deterministic: the same inputs give the same bytes (no timestamps).

pub mod build;
pub mod display;
pub mod figure;
pub mod font;
#[cfg(feature = "rerun")]
pub mod record;
pub mod table;

use std::path::{Path, PathBuf};

use serde::Serialize;

pub use figure::{Figure, Plot, Series};
pub use table::Table;

/// Version of the report layout.
pub const REPORT_VERSION: u32 = 1;

/// A figure format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Raster, 800 × 520.
    Png,
    /// Vector.
    Svg,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "png" => Ok(Format::Png),
            "svg" => Ok(Format::Svg),
            o => Err(format!("unknown figure format `{o}`: use png or svg")),
        }
    }
}

/// Everything a report holds before it is written.
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// Title.
    pub title: String,
    /// One paragraph saying what the input was.
    pub summary: String,
    /// Figures, in order.
    pub figures: Vec<Figure>,
    /// Tables, in order.
    pub tables: Vec<Table>,
    /// Input files (hashed into the provenance).
    pub inputs: Vec<PathBuf>,
    /// Seeds involved.
    pub seeds: Vec<u64>,
    /// The configuration text (TOML) of the input, if any.
    pub config: Option<String>,
}

/// Provenance of a report.
#[derive(Debug, Clone, Serialize)]
pub struct Provenance {
    /// Report layout version.
    pub version: u32,
    /// (path, sha256) of every input file.
    pub inputs: Vec<(String, String)>,
    /// `git rev-parse HEAD` of the working directory, when it is a git checkout.
    pub git_revision: Option<String>,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Crate versions.
    pub crates: Vec<(String, String)>,
    /// The input's configuration.
    pub config: Option<String>,
}

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Reading the input.
    #[error(transparent)]
    Read(#[from] crate::io::ReadError),
    /// Drawing a figure.
    #[error("figure `{name}`: {detail}")]
    Draw {
        /// Figure.
        name: String,
        /// What went wrong.
        detail: String,
    },
    /// The input is not a run, an experiment or a preference set.
    #[error("{0}")]
    Input(String),
}

fn io(path: &Path, e: std::io::Error) -> ReportError {
    crate::io::ReadError::io(path, e).into()
}

fn provenance(r: &Report) -> Provenance {
    let inputs = r
        .inputs
        .iter()
        .filter(|p| p.is_file())
        .map(|p| {
            (
                p.display().to_string(),
                crate::io::sha256_file(p).unwrap_or_else(|e| format!("unreadable: {e}")),
            )
        })
        .collect();
    let git_revision = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    Provenance {
        version: REPORT_VERSION,
        inputs,
        git_revision,
        seeds: r.seeds.clone(),
        crates: vec![
            ("uapa-core".into(), env!("CARGO_PKG_VERSION").into()),
            ("burn".into(), "0.22.1".into()),
            ("polars".into(), "0.55".into()),
            ("plotters".into(), "0.3.7".into()),
            ("mujoco-rs".into(), "7.0.0 (MuJoCo 3.17.0)".into()),
        ],
        config: r.config.clone(),
    }
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Writes the report into `out`; returns the files written.
pub fn write(r: &Report, out: &Path, formats: &[Format]) -> Result<Vec<PathBuf>, ReportError> {
    let figs = out.join("figures");
    let tabs = out.join("tables");
    for d in [&figs, &tabs] {
        std::fs::create_dir_all(d).map_err(|e| io(d, e))?;
    }
    let mut written = Vec::new();
    let mut md = format!("# {}\n\n{}\n\n", r.title, r.summary);
    let mut html = format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{t}</title>\n<style>body{{font-family:DejaVu Sans,sans-serif;max-width:900px;margin:2em auto;color:#222}}table{{border-collapse:collapse}}td,th{{padding:4px 10px;border-bottom:1px solid #ccc}}pre{{background:#f6f6f6;padding:1em;overflow:auto}}</style></head><body>\n<h1>{t}</h1>\n<p>{s}</p>\n",
        t = html_escape(&r.title),
        s = html_escape(&r.summary)
    );
    md.push_str("## Figures\n\n");
    html.push_str("<h2>Figures</h2>\n");
    for f in &r.figures {
        let svg = figure::svg(f).map_err(|d| ReportError::Draw {
            name: f.name.clone(),
            detail: d,
        })?;
        if formats.contains(&Format::Svg) {
            let p = figs.join(format!("{}.svg", f.name));
            crate::io::write_atomic(&p, svg.as_bytes()).map_err(|e| io(&p, e))?;
            written.push(p);
        }
        if formats.contains(&Format::Png) {
            let p = figs.join(format!("{}.png", f.name));
            let tmp = figs.join(format!(".{}.tmp.png", f.name));
            figure::png(f, &tmp).map_err(|d| ReportError::Draw {
                name: f.name.clone(),
                detail: d,
            })?;
            std::fs::rename(&tmp, &p).map_err(|e| io(&p, e))?;
            written.push(p);
        }
        let ext = if formats.contains(&Format::Png) {
            "png"
        } else {
            "svg"
        };
        md.push_str(&format!("![{}](figures/{}.{ext})\n\n", f.title, f.name));
        // Inline SVG keeps index.html self-contained; the XML prolog is dropped.
        let body = svg.trim_start_matches(|c| c != '<');
        let body = match body.find("<svg") {
            Some(i) => &body[i..],
            None => body,
        };
        html.push_str(&format!(
            "<figure>{body}<figcaption>{}</figcaption></figure>\n",
            html_escape(&f.title)
        ));
    }
    md.push_str("## Tables\n\n");
    html.push_str("<h2>Tables</h2>\n");
    for t in &r.tables {
        let pm = tabs.join(format!("{}.md", t.name));
        crate::io::write_atomic(&pm, t.markdown().as_bytes()).map_err(|e| io(&pm, e))?;
        let pt = tabs.join(format!("{}.tex", t.name));
        crate::io::write_atomic(&pt, t.latex().as_bytes()).map_err(|e| io(&pt, e))?;
        written.extend([pm, pt]);
        md.push_str(&format!("**{}**\n\n{}\n", t.caption, t.markdown()));
        html.push_str(&t.html());
    }
    let prov = provenance(r);
    let pj = out.join("provenance.json");
    let prov_text = serde_json::to_string_pretty(&prov).expect("serialisable");
    crate::io::write_atomic(&pj, prov_text.as_bytes()).map_err(|e| io(&pj, e))?;
    written.push(pj);
    md.push_str("## Provenance\n\n");
    md.push_str(&format!(
        "- git revision: `{}`\n- seeds: {:?}\n",
        prov.git_revision.as_deref().unwrap_or("unknown"),
        prov.seeds
    ));
    for (p, h) in &prov.inputs {
        md.push_str(&format!("- `{p}`: sha256 `{h}`\n"));
    }
    for (c, v) in &prov.crates {
        md.push_str(&format!("- {c} {v}\n"));
    }
    if let Some(c) = &r.config {
        md.push_str(&format!(
            "\nConfiguration:\n\n```toml\n{}\n```\n",
            c.trim_end()
        ));
    }
    html.push_str(&format!(
        "<h2>Provenance</h2>\n<pre>{}</pre>\n</body></html>\n",
        html_escape(&prov_text)
    ));
    let p = out.join("report.md");
    crate::io::write_atomic(&p, md.as_bytes()).map_err(|e| io(&p, e))?;
    written.push(p);
    let p = out.join("index.html");
    crate::io::write_atomic(&p, html.as_bytes()).map_err(|e| io(&p, e))?;
    written.push(p);
    Ok(written)
}
