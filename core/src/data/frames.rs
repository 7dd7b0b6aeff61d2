//! polars DataFrame views of trajectories, pairs and votes (written to Parquet/CSV by
//! [`crate::io::tables`]).
//!
//! Every surface (CLI, TUI, notebooks, reports) shows tables built here, so they agree.

use polars::prelude::*;

use super::prefs::PreferenceSet;
use super::store::TrajectoryStore;

/// One row per episode: `episode, name, start, len, return, end`.
pub fn episodes(store: &TrajectoryStore) -> PolarsResult<DataFrame> {
    let e = &store.episodes;
    DataFrame::new(
        e.len(),
        vec![
            Column::new("episode".into(), (0..e.len() as u32).collect::<Vec<_>>()),
            Column::new(
                "name".into(),
                e.iter()
                    .map(|x| x.name.clone())
                    .collect::<Vec<Option<String>>>(),
            ),
            Column::new(
                "start".into(),
                e.iter().map(|x| x.start as u64).collect::<Vec<_>>(),
            ),
            Column::new(
                "len".into(),
                e.iter().map(|x| x.len as u64).collect::<Vec<_>>(),
            ),
            Column::new(
                "return".into(),
                e.iter().map(|x| x.ret).collect::<Vec<Option<f64>>>(),
            ),
            Column::new(
                "end".into(),
                e.iter().map(|x| x.end.as_str()).collect::<Vec<_>>(),
            ),
        ],
    )
}

/// One row per transition: `row, episode, t, reward, terminal, timeout, obs_<i>…, act_<j>…`.
pub fn transitions(store: &TrajectoryStore) -> PolarsResult<DataFrame> {
    let n = store.len();
    let mut ep = Vec::with_capacity(n);
    let mut t = Vec::with_capacity(n);
    for (i, e) in store.episodes.iter().enumerate() {
        for k in 0..e.len {
            ep.push(i as u32);
            t.push(k as u32);
        }
    }
    let mut cols = vec![
        Column::new("row".into(), (0..n as u64).collect::<Vec<_>>()),
        Column::new("episode".into(), ep),
        Column::new("t".into(), t),
    ];
    if let Some(r) = &store.rewards {
        cols.push(Column::new("reward".into(), r.clone()));
    }
    cols.push(Column::new("terminal".into(), store.terminals.clone()));
    cols.push(Column::new("timeout".into(), store.timeouts.clone()));
    for (prefix, m) in [("obs", &store.observations), ("act", &store.actions)] {
        if m.rows != n {
            continue;
        }
        for j in 0..m.cols {
            let v: Vec<f32> = (0..n).map(|i| m.data[i * m.cols + j]).collect();
            cols.push(Column::new(format!("{prefix}_{j}").into(), v));
        }
    }
    DataFrame::new(n, cols)
}

/// One row per pair: `pair, a_start, a_len, b_start, b_len, first, second, tie` (all groups
/// and rounds summed).
pub fn pairs(set: &PreferenceSet) -> PolarsResult<DataFrame> {
    let n = set.pairs.len();
    let mut sums = vec![[0u32; 3]; n];
    for v in &set.votes {
        let s = &mut sums[v.pair as usize];
        s[0] += v.first;
        s[1] += v.second;
        s[2] += v.tie;
    }
    let seg = |f: fn(&PreferenceSet, u32) -> (u64, u32)| -> (Vec<u64>, Vec<u32>) {
        (0..n as u32).map(|p| f(set, p)).unzip()
    };
    let (a_start, a_len) = seg(|s, p| {
        let x = s.pair_segments(p).0;
        (x.start, x.len)
    });
    let (b_start, b_len) = seg(|s, p| {
        let x = s.pair_segments(p).1;
        (x.start, x.len)
    });
    DataFrame::new(
        n,
        vec![
            Column::new("pair".into(), (0..n as u32).collect::<Vec<_>>()),
            Column::new("a_start".into(), a_start),
            Column::new("a_len".into(), a_len),
            Column::new("b_start".into(), b_start),
            Column::new("b_len".into(), b_len),
            Column::new(
                "first".into(),
                sums.iter().map(|s| s[0]).collect::<Vec<_>>(),
            ),
            Column::new(
                "second".into(),
                sums.iter().map(|s| s[1]).collect::<Vec<_>>(),
            ),
            Column::new("tie".into(), sums.iter().map(|s| s[2]).collect::<Vec<_>>()),
        ],
    )
}

/// One row per tally: `pair, group, round, first, second, tie, a_start, b_start, len`.
pub fn votes(set: &PreferenceSet) -> PolarsResult<DataFrame> {
    let v = &set.votes;
    let mut cols = vec![
        Column::new("pair".into(), v.iter().map(|x| x.pair).collect::<Vec<_>>()),
        Column::new(
            "group".into(),
            v.iter()
                .map(|x| set.groups[x.group as usize].name.as_str())
                .collect::<Vec<_>>(),
        ),
        Column::new(
            "round".into(),
            v.iter().map(|x| x.round as u32).collect::<Vec<_>>(),
        ),
        Column::new(
            "first".into(),
            v.iter().map(|x| x.first).collect::<Vec<_>>(),
        ),
        Column::new(
            "second".into(),
            v.iter().map(|x| x.second).collect::<Vec<_>>(),
        ),
        Column::new("tie".into(), v.iter().map(|x| x.tie).collect::<Vec<_>>()),
    ];
    cols.extend(pair_segment_columns(set, v.iter().map(|x| x.pair)));
    DataFrame::new(v.len(), cols)
}

/// `a_start, b_start, len` of the given pairs (`len` is the first segment's; the label
/// files give both segments one length).
pub fn pair_segment_columns(set: &PreferenceSet, pairs: impl Iterator<Item = u32>) -> Vec<Column> {
    let segs: Vec<_> = pairs.map(|p| set.pair_segments(p)).collect();
    vec![
        Column::new(
            "a_start".into(),
            segs.iter().map(|s| s.0.start).collect::<Vec<_>>(),
        ),
        Column::new(
            "b_start".into(),
            segs.iter().map(|s| s.1.start).collect::<Vec<_>>(),
        ),
        Column::new(
            "len".into(),
            segs.iter().map(|s| s.0.len).collect::<Vec<_>>(),
        ),
    ]
}
