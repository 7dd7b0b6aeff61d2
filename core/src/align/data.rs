//! What the preference losses read from a preference set: the labelled pairs of a round
//! (soft labels, ties) and the wins and losses per segment. The segments themselves, cut
//! into policy windows, are [`crate::policy::segments`].

use crate::data::prefs::PreferenceSet;

/// Wins and losses per segment from the votes of the rounds `rounds` selects (all groups),
/// with ties counted at `tie_weight` on both sides.
pub fn counts_in_rounds(
    set: &PreferenceSet,
    rounds: impl Fn(u16) -> bool,
    tie_weight: f64,
) -> (Vec<f64>, Vec<f64>) {
    let n = set.segments.len();
    let (mut won, mut lost) = (vec![0.0; n], vec![0.0; n]);
    for v in set.votes.iter().filter(|v| rounds(v.round)) {
        let p = set.pairs[v.pair as usize];
        let (a, b) = (p.a as usize, p.b as usize);
        let (f, s, t) = (v.first as f64, v.second as f64, v.tie as f64 * tie_weight);
        won[a] += f + t;
        lost[a] += s + t;
        won[b] += s + t;
        lost[b] += f + t;
    }
    (won, lost)
}

/// How ties are used by the preference losses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Ties {
    /// Ties are ignored; a pair with only ties is left out.
    Drop,
    /// A tie is half a vote for each side (soft label ½).
    #[default]
    Half,
}

/// The labelled pairs of one round: (pair id, y = share of the first segment).
pub fn round_pairs(set: &PreferenceSet, round: u16, ties: Ties) -> Vec<(u32, f32)> {
    let mut acc: std::collections::BTreeMap<u32, (f64, f64)> = Default::default();
    for v in set.votes.iter().filter(|v| v.round == round) {
        let t = match ties {
            Ties::Drop => 0.0,
            Ties::Half => 0.5 * v.tie as f64,
        };
        let e = acc.entry(v.pair).or_default();
        e.0 += v.first as f64 + t;
        e.1 += v.second as f64 + t;
    }
    acc.into_iter()
        .filter(|(_, (f, s))| f + s > 0.0)
        .map(|(p, (f, s))| (p, (f / (f + s)) as f32))
        .collect()
}
