//! polars DataFrames of a diagnostics [`Report`], one per table; column names are part of
//! the public format (Parquet files written by `uapa diagnose`).

use polars::prelude::*;

use super::beta::BetaPosterior;
use super::Report;
use crate::data::frames::pair_segment_columns;
use crate::data::prefs::PreferenceSet;

/// `rank, pair, a_start, b_start, len` for a ranked list of pairs.
fn ranked_pair_columns(set: &PreferenceSet, pairs: &[u32]) -> Vec<Column> {
    let mut cols = vec![
        Column::new("rank".into(), (1..=pairs.len() as u32).collect::<Vec<_>>()),
        Column::new("pair".into(), pairs.to_vec()),
    ];
    cols.extend(pair_segment_columns(set, pairs.iter().copied()));
    cols
}

fn posterior_columns(ps: &[BetaPosterior], mass: f64) -> Vec<Column> {
    let et: Vec<(f64, f64)> = ps.iter().map(|p| p.equal_tailed(mass)).collect();
    let hpd: Vec<(f64, f64)> = ps.iter().map(|p| p.highest_density(mass)).collect();
    vec![
        Column::new(
            "alpha".into(),
            ps.iter().map(|p| p.alpha).collect::<Vec<_>>(),
        ),
        Column::new("beta".into(), ps.iter().map(|p| p.beta).collect::<Vec<_>>()),
        Column::new(
            "mean".into(),
            ps.iter().map(|p| p.mean()).collect::<Vec<_>>(),
        ),
        Column::new(
            "variance".into(),
            ps.iter().map(|p| p.variance()).collect::<Vec<_>>(),
        ),
        Column::new("et_lo".into(), et.iter().map(|x| x.0).collect::<Vec<_>>()),
        Column::new("et_hi".into(), et.iter().map(|x| x.1).collect::<Vec<_>>()),
        Column::new("hpd_lo".into(), hpd.iter().map(|x| x.0).collect::<Vec<_>>()),
        Column::new("hpd_hi".into(), hpd.iter().map(|x| x.1).collect::<Vec<_>>()),
        Column::new(
            "effective_count".into(),
            ps.iter().map(|p| p.effective_count()).collect::<Vec<_>>(),
        ),
    ]
}

/// `segment, start, len, pairs, won, lost, [return], alpha … effective_count`.
pub fn segments(r: &Report, mass: f64) -> PolarsResult<DataFrame> {
    let s = &r.segments;
    let mut cols = vec![
        Column::new(
            "segment".into(),
            s.iter().map(|x| x.segment).collect::<Vec<_>>(),
        ),
        Column::new(
            "start".into(),
            s.iter().map(|x| x.start).collect::<Vec<_>>(),
        ),
        Column::new("len".into(), s.iter().map(|x| x.len).collect::<Vec<_>>()),
        Column::new(
            "pairs".into(),
            s.iter().map(|x| x.pairs).collect::<Vec<_>>(),
        ),
        Column::new("won".into(), s.iter().map(|x| x.won).collect::<Vec<_>>()),
        Column::new("lost".into(), s.iter().map(|x| x.lost).collect::<Vec<_>>()),
    ];
    if let Some(ret) = &r.segment_returns {
        cols.push(Column::new("return".into(), ret.clone()));
    }
    let ps: Vec<BetaPosterior> = s.iter().map(|x| x.posterior).collect();
    cols.extend(posterior_columns(&ps, mass));
    DataFrame::new(s.len(), cols)
}

/// `episode, name, return, segments, won, lost, alpha … effective_count`; `None` without a
/// dataset.
pub fn trajectories(r: &Report, mass: f64) -> Option<PolarsResult<DataFrame>> {
    let t = r.trajectories.as_ref()?;
    let mut cols = vec![
        Column::new(
            "episode".into(),
            t.iter().map(|x| x.episode as u64).collect::<Vec<_>>(),
        ),
        Column::new(
            "name".into(),
            t.iter().map(|x| x.name.clone()).collect::<Vec<_>>(),
        ),
        Column::new("return".into(), t.iter().map(|x| x.ret).collect::<Vec<_>>()),
        Column::new(
            "segments".into(),
            t.iter().map(|x| x.segments).collect::<Vec<_>>(),
        ),
        Column::new("won".into(), t.iter().map(|x| x.won).collect::<Vec<_>>()),
        Column::new("lost".into(), t.iter().map(|x| x.lost).collect::<Vec<_>>()),
    ];
    let ps: Vec<BetaPosterior> = t.iter().map(|x| x.posterior).collect();
    cols.extend(posterior_columns(&ps, mass));
    Some(DataFrame::new(t.len(), cols))
}

/// Per pair: `pair, a_start, b_start, len, first, second, tie, majority, majority_share,
/// entropy_bits, alpha, beta, p_first, variance, dissenting, rounds, flipped`, and
/// `p_strength` = P(φ_a > φ_b) from the segment posteriors when `strength` is set.
pub fn pairs(set: &PreferenceSet, r: &Report, strength: bool) -> PolarsResult<DataFrame> {
    let p = &r.pairs;
    let names = |ids: &[u16]| {
        ids.iter()
            .map(|&g| set.groups[g as usize].name.as_str())
            .collect::<Vec<_>>()
            .join(",")
    };
    let mut cols = vec![Column::new(
        "pair".into(),
        p.iter().map(|x| x.pair).collect::<Vec<_>>(),
    )];
    cols.extend(pair_segment_columns(set, p.iter().map(|x| x.pair)));
    cols.extend([
        Column::new(
            "first".into(),
            p.iter().map(|x| x.first).collect::<Vec<_>>(),
        ),
        Column::new(
            "second".into(),
            p.iter().map(|x| x.second).collect::<Vec<_>>(),
        ),
        Column::new("tie".into(), p.iter().map(|x| x.tie).collect::<Vec<_>>()),
        Column::new(
            "majority".into(),
            p.iter().map(|x| x.majority.as_str()).collect::<Vec<_>>(),
        ),
        Column::new(
            "majority_share".into(),
            p.iter().map(|x| x.majority_share).collect::<Vec<_>>(),
        ),
        Column::new(
            "entropy_bits".into(),
            p.iter().map(|x| x.entropy_bits).collect::<Vec<_>>(),
        ),
        Column::new(
            "alpha".into(),
            p.iter().map(|x| x.posterior.alpha).collect::<Vec<_>>(),
        ),
        Column::new(
            "beta".into(),
            p.iter().map(|x| x.posterior.beta).collect::<Vec<_>>(),
        ),
        Column::new(
            "p_first".into(),
            p.iter().map(|x| x.posterior.mean()).collect::<Vec<_>>(),
        ),
        Column::new(
            "variance".into(),
            p.iter().map(|x| x.posterior.variance()).collect::<Vec<_>>(),
        ),
        Column::new(
            "dissenting".into(),
            p.iter().map(|x| names(&x.dissenting)).collect::<Vec<_>>(),
        ),
        Column::new(
            "rounds".into(),
            p.iter().map(|x| x.rounds as u32).collect::<Vec<_>>(),
        ),
        Column::new(
            "flipped".into(),
            p.iter().map(|x| x.flipped).collect::<Vec<_>>(),
        ),
    ]);
    if strength {
        let v: Vec<f64> = p
            .iter()
            .map(|x| {
                let pr = set.pairs[x.pair as usize];
                let (a, b) = (
                    &r.segments[pr.a as usize].posterior,
                    &r.segments[pr.b as usize].posterior,
                );
                a.prob_greater(b)
            })
            .collect();
        cols.push(Column::new("p_strength".into(), v));
    }
    DataFrame::new(p.len(), cols)
}

/// Per group: `group, name, kind, votes, tie_rate, compared, agreement, reliability,
/// conf_first, conf_second, conf_tie` (Dawid–Skene diagonal).
pub fn groups(set: &PreferenceSet, r: &Report) -> PolarsResult<DataFrame> {
    let g = &r.groups;
    let ds = &r.dawid_skene;
    let diag = |k: usize| {
        g.iter()
            .map(|x| ds.confusion.get(x.group as usize).map(|c| c[k][k]))
            .collect::<Vec<_>>()
    };
    DataFrame::new(
        g.len(),
        vec![
            Column::new(
                "group".into(),
                g.iter().map(|x| x.group as u32).collect::<Vec<_>>(),
            ),
            Column::new(
                "name".into(),
                g.iter().map(|x| x.name.as_str()).collect::<Vec<_>>(),
            ),
            Column::new(
                "kind".into(),
                g.iter()
                    .map(|x| format!("{:?}", set.groups[x.group as usize].kind).to_lowercase())
                    .collect::<Vec<_>>(),
            ),
            Column::new(
                "votes".into(),
                g.iter().map(|x| x.votes).collect::<Vec<_>>(),
            ),
            Column::new(
                "tie_rate".into(),
                g.iter().map(|x| x.tie_rate).collect::<Vec<_>>(),
            ),
            Column::new(
                "compared".into(),
                g.iter().map(|x| x.compared as u64).collect::<Vec<_>>(),
            ),
            Column::new(
                "agreement".into(),
                g.iter().map(|x| x.agreement).collect::<Vec<_>>(),
            ),
            Column::new(
                "reliability".into(),
                g.iter()
                    .map(|x| ds.reliability.get(x.group as usize).copied())
                    .collect::<Vec<_>>(),
            ),
            Column::new("conf_first".into(), diag(0)),
            Column::new("conf_second".into(), diag(1)),
            Column::new("conf_tie".into(), diag(2)),
        ],
    )
}

/// Per round: `round, votes, pairs, tie_rate, fleiss_kappa, compared_with_previous,
/// flips_from_previous`.
pub fn rounds(r: &Report) -> PolarsResult<DataFrame> {
    let x = &r.set.rounds;
    DataFrame::new(
        x.len(),
        vec![
            Column::new(
                "round".into(),
                x.iter().map(|s| s.round as u32).collect::<Vec<_>>(),
            ),
            Column::new(
                "votes".into(),
                x.iter().map(|s| s.votes).collect::<Vec<_>>(),
            ),
            Column::new(
                "pairs".into(),
                x.iter().map(|s| s.pairs as u64).collect::<Vec<_>>(),
            ),
            Column::new(
                "tie_rate".into(),
                x.iter().map(|s| s.tie_rate).collect::<Vec<_>>(),
            ),
            Column::new(
                "fleiss_kappa".into(),
                x.iter().map(|s| s.fleiss_kappa).collect::<Vec<_>>(),
            ),
            Column::new(
                "compared_with_previous".into(),
                x.iter()
                    .map(|s| s.compared_with_previous as u64)
                    .collect::<Vec<_>>(),
            ),
            Column::new(
                "flips_from_previous".into(),
                x.iter()
                    .map(|s| s.flips_from_previous as u64)
                    .collect::<Vec<_>>(),
            ),
        ],
    )
}

/// Suspects, ranked: `rank, pair, a_start, b_start, len, group, label, votes_first,
/// votes_second, others_first, others_second, contradiction, surprisal`.
pub fn suspects(set: &PreferenceSet, r: &Report) -> PolarsResult<DataFrame> {
    let s = &r.suspects;
    let ids: Vec<u32> = s.iter().map(|x| x.pair).collect();
    let mut cols = ranked_pair_columns(set, &ids);
    cols.extend([
        Column::new(
            "group".into(),
            s.iter().map(|x| x.group_name.as_str()).collect::<Vec<_>>(),
        ),
        Column::new(
            "label".into(),
            s.iter().map(|x| x.label.as_str()).collect::<Vec<_>>(),
        ),
        Column::new(
            "votes_first".into(),
            s.iter().map(|x| x.votes.0).collect::<Vec<_>>(),
        ),
        Column::new(
            "votes_second".into(),
            s.iter().map(|x| x.votes.1).collect::<Vec<_>>(),
        ),
        Column::new(
            "others_first".into(),
            s.iter().map(|x| x.others.0).collect::<Vec<_>>(),
        ),
        Column::new(
            "others_second".into(),
            s.iter().map(|x| x.others.1).collect::<Vec<_>>(),
        ),
        Column::new(
            "contradiction".into(),
            s.iter().map(|x| x.contradiction).collect::<Vec<_>>(),
        ),
        Column::new(
            "surprisal".into(),
            s.iter().map(|x| x.surprisal).collect::<Vec<_>>(),
        ),
    ]);
    DataFrame::new(s.len(), cols)
}

/// Suggested queries, ranked: `rank, pair, a_start, b_start, len, eig, variance, mean`.
pub fn queries(set: &PreferenceSet, r: &Report) -> PolarsResult<DataFrame> {
    let q = &r.queries;
    let ids: Vec<u32> = q.iter().map(|x| x.pair).collect();
    let mut cols = ranked_pair_columns(set, &ids);
    cols.extend([
        Column::new("eig".into(), q.iter().map(|x| x.eig).collect::<Vec<_>>()),
        Column::new(
            "variance".into(),
            q.iter().map(|x| x.variance).collect::<Vec<_>>(),
        ),
        Column::new("mean".into(), q.iter().map(|x| x.mean).collect::<Vec<_>>()),
    ]);
    DataFrame::new(q.len(), cols)
}

/// Reliability bins: `lo, hi, count, mean_prediction, mean_outcome`.
pub fn calibration(c: &super::calibration::Calibration) -> PolarsResult<DataFrame> {
    let b = &c.bins;
    DataFrame::new(
        b.len(),
        vec![
            Column::new("lo".into(), b.iter().map(|x| x.lo).collect::<Vec<_>>()),
            Column::new("hi".into(), b.iter().map(|x| x.hi).collect::<Vec<_>>()),
            Column::new(
                "count".into(),
                b.iter().map(|x| x.count as u64).collect::<Vec<_>>(),
            ),
            Column::new(
                "mean_prediction".into(),
                b.iter().map(|x| x.mean_prediction).collect::<Vec<_>>(),
            ),
            Column::new(
                "mean_outcome".into(),
                b.iter().map(|x| x.mean_outcome).collect::<Vec<_>>(),
            ),
        ],
    )
}

/// Regret margins: `pair, margin, majority, agrees, return_gap`.
pub fn margins(m: &[super::margins::Margin]) -> PolarsResult<DataFrame> {
    DataFrame::new(
        m.len(),
        vec![
            Column::new("pair".into(), m.iter().map(|x| x.pair).collect::<Vec<_>>()),
            Column::new(
                "margin".into(),
                m.iter().map(|x| x.margin).collect::<Vec<_>>(),
            ),
            Column::new(
                "majority".into(),
                m.iter().map(|x| x.majority.as_str()).collect::<Vec<_>>(),
            ),
            Column::new(
                "agrees".into(),
                m.iter().map(|x| x.agrees).collect::<Vec<_>>(),
            ),
            Column::new(
                "return_gap".into(),
                m.iter().map(|x| x.return_gap).collect::<Vec<_>>(),
            ),
        ],
    )
}
