//! `uapa diagnose`: run the diagnostics, print a summary, write the tables.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context, Result};
use uapa_core::diagnostics::{self, tables, Options, Report};
use uapa_core::io::inspect::{self, Loaded};
use uapa_core::io::tables as table_files;
use uapa_core::PreferenceSet;

use crate::cli::DiagnoseArgs;
use crate::out;

/// Runs `uapa diagnose`.
pub fn run(a: DiagnoseArgs) -> Result<()> {
    let (set, _) = inspect::load_preferences(&a.inputs, &Default::default())?;
    let store = match &a.dataset {
        Some(ds) => match inspect::load(ds)? {
            Loaded::Store { store, .. } => Some(store),
            Loaded::Prefs { .. } => bail!(
                "--dataset must be a D4RL or robomimic file, {} is not",
                ds.display()
            ),
        },
        None => None,
    };
    let opts = Options {
        prior: a.prior,
        tie_weight: a.tie_weight,
        group_weights: a.group_weight.iter().cloned().collect(),
        mass: a.mass,
        ..Default::default()
    };
    let report = diagnostics::diagnose(&set, store.as_deref(), &opts)?;
    if let Some(dir) = &a.out {
        write_tables(&set, &report, &a, dir)?;
    }
    if a.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        out::emit(&summary(&set, &report, a.top));
        if let Some(dir) = &a.out {
            outln!("tables written to {}/", dir.display());
        }
    }
    Ok(())
}

fn write_tables(set: &PreferenceSet, r: &Report, a: &DiagnoseArgs, out: &Path) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let put =
        |name: &str, df: polars::prelude::PolarsResult<polars::prelude::DataFrame>| -> Result<()> {
            let mut df = df?;
            table_files::write(&mut df, &out.join(name))?;
            Ok(())
        };
    put("segments.parquet", tables::segments(r, a.mass))?;
    if let Some(t) = tables::trajectories(r, a.mass) {
        put("trajectories.parquet", t)?;
    }
    put("pairs.parquet", tables::pairs(set, r, a.strength))?;
    put("groups.parquet", tables::groups(set, r))?;
    put("rounds.parquet", tables::rounds(r))?;
    put("suspects.parquet", tables::suspects(set, r))?;
    put("suspects.csv", tables::suspects(set, r))?;
    put("queries.parquet", tables::queries(set, r))?;
    let json = serde_json::to_vec_pretty(r)?;
    uapa_core::io::write_atomic(&out.join("summary.json"), &json)
        .with_context(|| format!("writing {}", out.join("summary.json").display()))?;
    Ok(())
}

fn opt(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.4}")).unwrap_or_else(|| "—".into())
}

fn summary(set: &PreferenceSet, r: &Report, top: usize) -> String {
    let mut o = String::new();
    let w = &mut o;
    let s = &r.set;
    let _ = writeln!(
        w,
        "{} votes on {} pairs by {} groups; rounds {}",
        s.votes,
        s.pairs,
        s.groups,
        s.rounds.len()
    );
    let _ = writeln!(
        w,
        "  Fleiss κ {}   Krippendorff α {}   tie rate {:.3}   flip rate {} ({} of {} multi-round pairs)",
        opt(s.fleiss_kappa),
        opt(s.krippendorff_alpha),
        s.tie_rate,
        opt(s.flip_rate),
        s.flipped_pairs,
        s.multi_round_pairs
    );
    let _ = writeln!(w, "\ngroups (agreement with the other groups' majority; Dawid–Skene reliability, {} EM iterations{}):", r.dawid_skene.iterations, if r.dawid_skene.converged { "" } else { ", not converged" });
    let _ = writeln!(
        w,
        "  {:<22} {:>7} {:>8} {:>9} {:>10} {:>11}",
        "group", "votes", "ties", "compared", "agreement", "reliability"
    );
    for g in &r.groups {
        let _ = writeln!(
            w,
            "  {:<22} {:>7} {:>8.3} {:>9} {:>10} {:>11}",
            g.name,
            g.votes,
            g.tie_rate,
            g.compared,
            opt(g.agreement),
            opt(r.dawid_skene.reliability.get(g.group as usize).copied())
        );
    }
    match &r.trajectories {
        Some(t) => {
            let mut idx: Vec<usize> = (0..t.len()).collect();
            idx.sort_by(|&a, &b| {
                t[b].posterior
                    .variance()
                    .total_cmp(&t[a].posterior.variance())
                    .then(a.cmp(&b))
            });
            let _ = writeln!(
                w,
                "\n{} most uncertain trajectories (highest posterior variance):",
                top.min(t.len())
            );
            let _ = writeln!(
                w,
                "  {:>8} {:>8} {:>8} {:>7} {:>9} {:>10}",
                "episode", "α", "β", "mean", "variance", "return"
            );
            for &i in idx.iter().take(top) {
                let x = &t[i];
                let _ = writeln!(
                    w,
                    "  {:>8} {:>8.2} {:>8.2} {:>7.3} {:>9.5} {:>10}",
                    x.episode,
                    x.posterior.alpha,
                    x.posterior.beta,
                    x.posterior.mean(),
                    x.posterior.variance(),
                    x.ret
                        .map(|v| format!("{v:.1}"))
                        .unwrap_or_else(|| "—".into())
                );
            }
        }
        None => {
            let sg = &r.segments;
            let mut idx: Vec<usize> = (0..sg.len()).collect();
            idx.sort_by(|&a, &b| {
                sg[b]
                    .posterior
                    .variance()
                    .total_cmp(&sg[a].posterior.variance())
                    .then(a.cmp(&b))
            });
            let _ = writeln!(w, "\n{} most uncertain segments (highest posterior variance; give --dataset for trajectories):", top.min(sg.len()));
            let _ = writeln!(
                w,
                "  {:>10} {:>5} {:>7} {:>7} {:>7} {:>9}",
                "start", "len", "α", "β", "mean", "variance"
            );
            for &i in idx.iter().take(top) {
                let x = &sg[i];
                let _ = writeln!(
                    w,
                    "  {:>10} {:>5} {:>7.2} {:>7.2} {:>7.3} {:>9.5}",
                    x.start,
                    x.len,
                    x.posterior.alpha,
                    x.posterior.beta,
                    x.posterior.mean(),
                    x.posterior.variance()
                );
            }
        }
    }
    let _ = writeln!(
        w,
        "\ntop suspects (a group's label against the other groups' posterior):"
    );
    let _ = writeln!(
        w,
        "  {:>6} {:>10} {:>10} {:<22} {:>7} {:>10} {:>14}",
        "pair", "a_start", "b_start", "group", "label", "others", "contradiction"
    );
    for x in r.suspects.iter().take(top) {
        let (a, b) = set.pair_segments(x.pair);
        let _ = writeln!(
            w,
            "  {:>6} {:>10} {:>10} {:<22} {:>7} {:>10} {:>14.4}",
            x.pair,
            a.start,
            b.start,
            x.group_name,
            x.label.as_str(),
            format!("{}:{}", x.others.0, x.others.1),
            x.contradiction
        );
    }
    if r.suspects.is_empty() {
        let _ = writeln!(
            w,
            "  none (suspects need at least two groups voting on the same pair)"
        );
    }
    o
}
