//! Diagnostics against independent numbers: hand-worked cases, the committed reference
//! script's output (`tests/reference/diagnostics_ref.py`, pure-Python implementations),
//! property tests, and the real Uni-RLHF labels (reference counts from a separate Python
//! pass over the pickles).

mod common;

use proptest::prelude::*;
use serde_json::Value;

use uapa_core::data::prefs::{Group, GroupKind, IndexSpace, PreferenceSet, Segment, Vote};
use uapa_core::diagnostics::agreement::{fleiss_kappa, krippendorff_alpha};
use uapa_core::diagnostics::calibration::calibration;
use uapa_core::diagnostics::dawid_skene::dawid_skene_counts;
use uapa_core::diagnostics::margins::{pearson, ranks, regret_margins};
use uapa_core::diagnostics::pairs::{entropy_bits, Majority};
use uapa_core::diagnostics::{diagnose, BetaPosterior, Options};
use uapa_core::io::inspect::{self, Detected};
use uapa_core::io::labels;

fn reference() -> Value {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/reference/diagnostics_ref.json"
    );
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tol {tol})");
}

fn seg(start: u64) -> Segment {
    Segment { start, len: 10 }
}

fn set_with_groups(names: &[&str]) -> PreferenceSet {
    let mut s = PreferenceSet::new(None, IndexSpace::Raw);
    for n in names {
        s.add_group(Group {
            name: n.to_string(),
            kind: GroupKind::Simulated,
            sources: vec![],
            note: String::new(),
        })
        .unwrap();
    }
    s
}

#[test]
fn paper_appendix_c_example() {
    // 9 of 10 raters prefer a over b; 5 of 10 prefer c over d.
    let mut s = set_with_groups(&["raters"]);
    s.add_vote(seg(0), seg(100), 0, 0, Vote::First, 9).unwrap();
    s.add_vote(seg(0), seg(100), 0, 0, Vote::Second, 1).unwrap();
    s.add_vote(seg(200), seg(300), 0, 0, Vote::First, 5)
        .unwrap();
    s.add_vote(seg(200), seg(300), 0, 0, Vote::Second, 5)
        .unwrap();
    let r = diagnose(&s, None, &Options::default()).unwrap();
    let a = r.segments[0].posterior;
    assert_eq!((a.alpha, a.beta), (10.0, 2.0));
    let c = r.segments[2].posterior;
    assert_eq!((c.alpha, c.beta), (6.0, 6.0));
    // Eq. 20 by hand: 10·2 / (12² · 13) and 6·6 / (12² · 13).
    close(a.variance(), 20.0 / 1872.0, 1e-15, "Var Beta(10,2)");
    close(c.variance(), 36.0 / 1872.0, 1e-15, "Var Beta(6,6)");
    assert!(a.variance() < c.variance());
    // The pair posterior of θ = P(a ≻ b) is the same Beta(10, 2).
    assert_eq!(
        (r.pairs[0].posterior.alpha, r.pairs[0].posterior.beta),
        (10.0, 2.0)
    );
}

#[test]
fn beta_against_reference_script() {
    let r = reference();
    for case in r["beta"].as_array().unwrap() {
        let (a, b) = (
            case["alpha"].as_f64().unwrap(),
            case["beta"].as_f64().unwrap(),
        );
        let p = BetaPosterior::new(a, b).unwrap();
        let w = format!("Beta({a},{b})");
        close(p.mean(), case["mean"].as_f64().unwrap(), 1e-15, &w);
        close(p.variance(), case["var"].as_f64().unwrap(), 1e-15, &w);
        close(p.cdf(0.5), case["cdf_half"].as_f64().unwrap(), 1e-10, &w);
        let (lo, hi) = p.equal_tailed(0.95);
        close(
            lo,
            case["et95"][0].as_f64().unwrap(),
            1e-9,
            &format!("{w} et lo"),
        );
        close(
            hi,
            case["et95"][1].as_f64().unwrap(),
            1e-9,
            &format!("{w} et hi"),
        );
        let (hl, hh) = p.highest_density(0.95);
        if a == 1.0 && b == 1.0 {
            // Uniform: every interval of width 0.95 is highest-density.
            close(hh - hl, 0.95, 1e-9, "uniform hpd width");
        } else {
            close(
                hl,
                case["hpd95"][0].as_f64().unwrap(),
                1e-6,
                &format!("{w} hpd lo"),
            );
            close(
                hh,
                case["hpd95"][1].as_f64().unwrap(),
                1e-6,
                &format!("{w} hpd hi"),
            );
            // At the HPD ends the density is equal (unimodal, both ends interior).
            if a > 1.0 && b > 1.0 {
                let (fl, fh) = (p.pdf(hl), p.pdf(hh));
                assert!((fl - fh).abs() / fl.max(fh) < 1e-4, "{w}: pdf {fl} vs {fh}");
            }
        }
        close(
            p.expected_information_gain(),
            case["eig"].as_f64().unwrap(),
            1e-7,
            &format!("{w} eig"),
        );
    }
    for case in r["p_greater"].as_array().unwrap() {
        let x = BetaPosterior::new(
            case["a"][0].as_f64().unwrap(),
            case["a"][1].as_f64().unwrap(),
        )
        .unwrap();
        let y = BetaPosterior::new(
            case["b"][0].as_f64().unwrap(),
            case["b"][1].as_f64().unwrap(),
        )
        .unwrap();
        close(
            x.prob_greater(&y),
            case["p"].as_f64().unwrap(),
            1e-4,
            "P(X > Y)",
        );
    }
    // Exact value for integer parameters: P(Beta(3,4) > Beta(5,2)) = 4/33.
    let p = BetaPosterior::new(3.0, 4.0)
        .unwrap()
        .prob_greater(&BetaPosterior::new(5.0, 2.0).unwrap());
    close(p, 4.0 / 33.0, 1e-8, "4/33");
}

fn table(v: &Value) -> Vec<Vec<u32>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_u64().unwrap() as u32)
                .collect()
        })
        .collect()
}

/// Fleiss' κ for K categories through the 3-category implementation: fold extra categories
/// is not possible, so this checks the 3-category tables and the 5-category classic via a
/// direct formula on the same reference.
fn fleiss_k(rows: &[Vec<u32>]) -> f64 {
    let k = rows[0].len();
    let n: f64 = rows[0].iter().sum::<u32>() as f64;
    let total = n * rows.len() as f64;
    let p: Vec<f64> = (0..k)
        .map(|j| rows.iter().map(|r| r[j] as f64).sum::<f64>() / total)
        .collect();
    let pe: f64 = p.iter().map(|x| x * x).sum();
    let pbar = rows
        .iter()
        .map(|r| (r.iter().map(|&x| (x * x) as f64).sum::<f64>() - n) / (n * (n - 1.0)))
        .sum::<f64>()
        / rows.len() as f64;
    (pbar - pe) / (1.0 - pe)
}

#[test]
fn agreement_against_reference_script() {
    let r = reference();
    // The classic 5-category table (κ = 0.210 in Fleiss' worked example).
    let fe = table(&r["fleiss_equal"]["table"]);
    close(
        fleiss_k(&fe),
        r["fleiss_equal"]["kappa"].as_f64().unwrap(),
        1e-12,
        "fleiss 5-cat",
    );
    close(
        r["fleiss_equal"]["kappa"].as_f64().unwrap(),
        0.210,
        5e-4,
        "Fleiss' worked example",
    );
    // Three categories with varying raters per item: the library implementation.
    let fv: Vec<[u32; 3]> = table(&r["fleiss_varying"]["table"])
        .iter()
        .map(|r| [r[0], r[1], r[2]])
        .collect();
    close(
        fleiss_kappa(fv.iter().copied()).unwrap(),
        r["fleiss_varying"]["kappa"].as_f64().unwrap(),
        1e-12,
        "fleiss varying",
    );
    close(
        krippendorff_alpha(fv.iter().copied()).unwrap(),
        r["krippendorff_varying"]["alpha"].as_f64().unwrap(),
        1e-12,
        "krippendorff",
    );
}

#[test]
fn dawid_skene_against_reference_script() {
    let r = reference();
    let ds_ref = &r["dawid_skene"];
    let counts: Vec<Vec<[f64; 3]>> = ds_ref["counts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|item| {
            item.as_array()
                .unwrap()
                .iter()
                .map(|g| {
                    let g = g.as_array().unwrap();
                    [
                        g[0].as_f64().unwrap(),
                        g[1].as_f64().unwrap(),
                        g[2].as_f64().unwrap(),
                    ]
                })
                .collect()
        })
        .collect();
    let ds = dawid_skene_counts(&counts, 1e-10, 1000);
    assert!(ds.converged);
    assert_eq!(ds.iterations as u64, ds_ref["iterations"].as_u64().unwrap());
    close(
        ds.log_likelihood,
        ds_ref["log_likelihood"].as_f64().unwrap(),
        1e-9,
        "ll",
    );
    for g in 0..3 {
        close(
            ds.reliability[g],
            ds_ref["accuracy"][g].as_f64().unwrap(),
            1e-9,
            "reliability",
        );
    }
    for k in 0..3 {
        close(
            ds.prior[k],
            ds_ref["prior"][k].as_f64().unwrap(),
            1e-9,
            "prior",
        );
    }
    // The contrarian group 2 is the least reliable.
    assert!(ds.reliability[2] < ds.reliability[0] && ds.reliability[2] < ds.reliability[1]);
}

#[test]
fn pair_majority_entropy_dissent_and_flips() {
    let mut s = set_with_groups(&["a", "b", "c"]);
    // Pair 0: round 0 first 3–0 (a), round 1 second 0–2 (b): flips. c says second.
    s.add_vote(seg(0), seg(10), 0, 0, Vote::First, 3).unwrap();
    s.add_vote(seg(0), seg(10), 1, 1, Vote::Second, 2).unwrap();
    s.add_vote(seg(0), seg(10), 2, 1, Vote::Second, 1).unwrap();
    // Pair 1: one of each → split, entropy log2 3.
    s.add_vote(seg(20), seg(30), 0, 0, Vote::First, 1).unwrap();
    s.add_vote(seg(20), seg(30), 1, 0, Vote::Second, 1).unwrap();
    s.add_vote(seg(20), seg(30), 2, 0, Vote::Tie, 1).unwrap();
    let r = diagnose(&s, None, &Options::default()).unwrap();
    let p0 = &r.pairs[0];
    assert_eq!((p0.first, p0.second, p0.tie), (3, 3, 0));
    assert_eq!(p0.majority, Majority::Split);
    assert!(p0.flipped);
    assert_eq!(p0.rounds, 2);
    close(p0.entropy_bits, 1.0, 1e-15, "entropy 3:3");
    let p1 = &r.pairs[1];
    assert_eq!(p1.majority, Majority::Split);
    close(p1.entropy_bits, 3f64.log2(), 1e-15, "entropy 1:1:1");
    // Ties count half for both sides: θ ~ Beta(1 + 1 + .5, 1 + 1 + .5).
    assert_eq!((p1.posterior.alpha, p1.posterior.beta), (2.5, 2.5));
    assert_eq!(r.set.multi_round_pairs, 1);
    assert_eq!(r.set.flipped_pairs, 1);
    assert_eq!(r.set.rounds[1].flips_from_previous, 1);
    close(r.set.tie_rate, 1.0 / 9.0, 1e-15, "tie rate");

    // Dissent: a decisive majority overruled by one group.
    let mut s = set_with_groups(&["a", "b"]);
    s.add_vote(seg(0), seg(10), 0, 0, Vote::First, 4).unwrap();
    s.add_vote(seg(0), seg(10), 1, 0, Vote::Second, 1).unwrap();
    let r = diagnose(&s, None, &Options::default()).unwrap();
    assert_eq!(r.pairs[0].majority, Majority::First);
    assert_eq!(r.pairs[0].dissenting, vec![1]);
    close(r.pairs[0].majority_share, 0.8, 1e-15, "share");
    assert_eq!(entropy_bits([0.0, 0.0, 0.0]), 0.0);
}

#[test]
fn group_weights_and_tie_policy_change_posteriors() {
    let mut s = set_with_groups(&["experts", "crowd"]);
    s.add_vote(seg(0), seg(10), 0, 0, Vote::First, 2).unwrap();
    s.add_vote(seg(0), seg(10), 1, 0, Vote::Second, 2).unwrap();
    s.add_vote(seg(0), seg(10), 1, 0, Vote::Tie, 2).unwrap();
    let mut o = Options::default();
    o.group_weights.insert("crowd".into(), 0.5);
    o.tie_weight = 0.0;
    let r = diagnose(&s, None, &o).unwrap();
    // a: won 2 (experts), lost 2·0.5 (crowd); ties ignored.
    assert_eq!(
        (r.segments[0].posterior.alpha, r.segments[0].posterior.beta),
        (3.0, 2.0)
    );
    o.group_weights.insert("nobody".into(), 1.0);
    assert!(diagnose(&s, None, &o)
        .unwrap_err()
        .to_string()
        .contains("no group named `nobody`"));
    let bad = Options {
        prior: (0.0, 1.0),
        ..Default::default()
    };
    assert!(diagnose(&s, None, &bad).is_err());
}

#[test]
fn suspects_rank_the_contradicted_group_first() {
    let mut s = set_with_groups(&["honest1", "honest2", "flipper"]);
    for (k, start) in [0u64, 20, 40].iter().enumerate() {
        s.add_vote(
            seg(*start),
            seg(start + 10),
            0,
            0,
            Vote::First,
            3 + k as u32,
        )
        .unwrap();
        s.add_vote(seg(*start), seg(start + 10), 1, 0, Vote::First, 2)
            .unwrap();
        s.add_vote(seg(*start), seg(start + 10), 2, 0, Vote::Second, 1)
            .unwrap();
    }
    let r = diagnose(&s, None, &Options::default()).unwrap();
    let top = &r.suspects[0];
    assert_eq!(top.group_name, "flipper");
    // Others on the most-voted pair: 5 + 2 first, 0 second → Beta(8, 1); P(θ > ½) = 1 − ½⁸.
    assert_eq!(top.others, (7, 0));
    close(
        top.contradiction,
        1.0 - 0.5f64.powi(8),
        1e-12,
        "contradiction",
    );
    assert!(r.suspects.iter().take(3).all(|x| x.group_name == "flipper"));
    assert!(r.suspects[3].contradiction < 0.5);
}

#[test]
fn queries_prefer_uncertain_pairs() {
    let mut s = set_with_groups(&["g"]);
    s.add_vote(seg(0), seg(10), 0, 0, Vote::First, 20).unwrap();
    s.add_vote(seg(20), seg(30), 0, 0, Vote::First, 1).unwrap();
    s.add_vote(seg(20), seg(30), 0, 0, Vote::Second, 1).unwrap();
    let r = diagnose(&s, None, &Options::default()).unwrap();
    assert_eq!(r.queries[0].pair, 1);
    assert!(r.queries[0].eig > r.queries[1].eig);
}

#[test]
fn calibration_hand_worked() {
    // Two bins. Bin [0, .5): preds .2, .4 → mean .3, outcomes 0, 1 → .5; bin [.5, 1]:
    // preds .6, 1.0 → .8, outcomes 1, .5 → .75. ECE = ½·.2 + ½·.05 = .125.
    let c = calibration(&[0.2, 0.4, 0.6, 1.0], &[0.0, 1.0, 1.0, 0.5], 2).unwrap();
    close(c.ece, 0.125, 1e-15, "ece");
    // Brier = (.04 + .36 + .16 + .25) / 4.
    close(c.brier, 0.81 / 4.0, 1e-15, "brier");
    assert_eq!(c.bins[1].count, 2);
    assert!(calibration(&[0.2], &[1.5], 2).is_err());
    assert!(calibration(&[0.2, 0.3], &[1.0], 2).is_err());
}

#[test]
fn regret_margins_sign_agreement_and_correlation() {
    let mut s = set_with_groups(&["g"]);
    s.add_vote(seg(0), seg(10), 0, 0, Vote::First, 1).unwrap(); // segs 0,1
    s.add_vote(seg(20), seg(30), 0, 0, Vote::Second, 1).unwrap(); // segs 2,3
    s.add_vote(seg(40), seg(50), 0, 0, Vote::First, 1).unwrap(); // segs 4,5
    let r = diagnose(&s, None, &Options::default()).unwrap();
    let adv = [1.0, 0.0, 0.0, 2.0, -1.0, 0.5];
    let ret = [10.0, 0.0, 1.0, 3.0, 0.0, 4.0];
    let (m, sum) = regret_margins(&s, &r.pairs, &adv, Some(&ret)).unwrap();
    assert_eq!(
        m.iter().map(|x| x.margin).collect::<Vec<_>>(),
        [1.0, -2.0, -1.5]
    );
    assert_eq!(
        m.iter().map(|x| x.agrees).collect::<Vec<_>>(),
        [Some(true), Some(true), Some(false)]
    );
    assert_eq!((sum.decided, sum.agree), (3, 2));
    // Return gaps 10, −2, −4: same order as margins 1, −2, −1.5? ranks (3,1,2) vs (3,2,1).
    close(sum.spearman.unwrap(), 0.5, 1e-12, "spearman");
    assert_eq!(ranks(&[3.0, 1.0, 3.0]), vec![2.5, 1.0, 2.5]);
    close(
        pearson(&[1.0, 2.0, 3.0], &[2.0, 4.0, 6.0]).unwrap(),
        1.0,
        1e-15,
        "pearson",
    );
    assert!(regret_margins(&s, &r.pairs, &adv[..5], None).is_err());
    let nan = [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert!(regret_margins(&s, &r.pairs, &nan, None).is_err());
}

#[test]
fn trajectory_posteriors_pool_segments_of_an_episode() {
    // Episodes of 10 rows each; raw index space; segments at 0 and 5 lie in episode 0.
    let store = common::synthetic_store(&[10, 10, 10], 1, 1, "timeout");
    let mut s = set_with_groups(&["g"]);
    let short = |st| Segment { start: st, len: 3 };
    s.add_vote(short(0), short(12), 0, 0, Vote::First, 2)
        .unwrap();
    s.add_vote(short(5), short(22), 0, 0, Vote::First, 1)
        .unwrap();
    let r = diagnose(&s, Some(&store), &Options::default()).unwrap();
    let t = r.trajectories.as_ref().unwrap();
    assert_eq!(t.len(), 3);
    assert_eq!((t[0].episode, t[0].segments), (0, 2));
    assert_eq!((t[0].posterior.alpha, t[0].posterior.beta), (4.0, 1.0));
    let rets = r.segment_returns.as_ref().unwrap();
    // Rewards are (row % 5) · 0.5: rows 0..3 → 0 + .5 + 1.
    close(rets[0], 1.5, 1e-12, "segment return");
    // A segment past the end is an error, not a panic.
    s.add_vote(short(40), short(0), 0, 0, Vote::Tie, 1).unwrap();
    assert!(diagnose(&s, Some(&store), &Options::default()).is_err());
}

proptest! {
    #[test]
    fn posterior_moments_stay_in_range(w in 0u32..500, l in 0u32..500, t in 0u32..50) {
        let mut s = set_with_groups(&["g"]);
        if w > 0 { s.add_vote(seg(0), seg(10), 0, 0, Vote::First, w).unwrap(); }
        if l > 0 { s.add_vote(seg(0), seg(10), 0, 0, Vote::Second, l).unwrap(); }
        if t > 0 { s.add_vote(seg(0), seg(10), 0, 0, Vote::Tie, t).unwrap(); }
        prop_assume!(w + l + t > 0);
        let r = diagnose(&s, None, &Options::default()).unwrap();
        for sp in &r.segments {
            let m = sp.posterior.mean();
            prop_assert!((0.0..=1.0).contains(&m));
            prop_assert!(sp.posterior.variance() <= 0.25);
        }
    }

    #[test]
    fn agreeing_votes_never_widen_intervals(a in 1.0f64..60.0, b in 1.0f64..60.0) {
        // An agreeing vote goes to the side the posterior already favours.
        let p = BetaPosterior::new(a, b).unwrap();
        let q = if a >= b { BetaPosterior::new(a + 1.0, b) } else { BetaPosterior::new(a, b + 1.0) }.unwrap();
        let (l0, h0) = p.equal_tailed(0.95);
        let (l1, h1) = q.equal_tailed(0.95);
        prop_assert!(h1 - l1 <= h0 - l0 + 1e-12, "ET {:?} -> {:?}", (l0, h0), (l1, h1));
        let (l0, h0) = p.highest_density(0.95);
        let (l1, h1) = q.highest_density(0.95);
        prop_assert!(h1 - l1 <= h0 - l0 + 1e-9, "HPD {:?} -> {:?}", (l0, h0), (l1, h1));
    }

    #[test]
    fn kappa_is_one_for_unanimous_votes(items in proptest::collection::vec((0usize..3, 2u32..9), 2..40)) {
        let cats: std::collections::HashSet<usize> = items.iter().map(|x| x.0).collect();
        prop_assume!(cats.len() >= 2);
        let rows: Vec<[u32; 3]> = items.iter().map(|&(c, n)| { let mut r = [0; 3]; r[c] = n; r }).collect();
        prop_assert!((fleiss_kappa(rows.iter().copied()).unwrap() - 1.0).abs() < 1e-12);
        prop_assert!((krippendorff_alpha(rows.iter().copied()).unwrap() - 1.0).abs() < 1e-12);
    }
}

#[test]
fn real_crowd_versus_scripted_teacher() {
    let Some(fx) = common::fixtures() else { return };
    let base = fx.join("clean_offline_rlhf");
    let load = |p: &str| {
        let Detected::Labels(f) = inspect::detect(&base.join(p)).unwrap() else {
            panic!()
        };
        labels::import(&f, &Default::default()).unwrap()
    };
    let mut set = load("crowdsource_human_labels/hopper-medium-replay-v2_human_labels");
    set.merge(&load(
        "generated_fake_labels/hopper-medium-replay-v2_fake_labels",
    ))
    .unwrap();
    let r = diagnose(&set, None, &Options::default()).unwrap();
    // Independent Python pass over the pickles (pairs aligned by their two starts):
    // both decisive on 1647 pairs, equal on 1064; κ = 0.222727, α = 0.222921.
    let crowd = &r.groups[0];
    assert_eq!(crowd.name, "uni-rlhf-crowd");
    assert_eq!(crowd.compared, 1647);
    close(
        crowd.agreement.unwrap(),
        1064.0 / 1647.0,
        1e-12,
        "agreement",
    );
    close(
        r.set.fleiss_kappa.unwrap(),
        0.2227269487008374,
        1e-9,
        "kappa",
    );
    close(
        r.set.krippendorff_alpha.unwrap(),
        0.22292126696366232,
        1e-9,
        "alpha",
    );
    close(r.set.tie_rate, (292.0 + 92.0) / 4000.0, 1e-15, "tie rate");
    assert!(r.dawid_skene.converged);
    // With only two groups Dawid–Skene cannot tell which one is right where they disagree
    // (it found 0.709 vs 0.705 here), so only check it is a proper probability.
    assert!(r
        .dawid_skene
        .reliability
        .iter()
        .all(|x| (0.0..=1.0).contains(x)));
    // Leave-one-group-out with one other group: every decisive disagreement is a suspect.
    let strong = r.suspects.iter().filter(|s| s.contradiction > 0.5).count();
    assert_eq!(strong, 2 * (1647 - 1064));

    // Preference-Transformer labels of the same task: length-100 segments at other starts,
    // so no pair coincides with Uni-RLHF's (checked independently in Python too).
    let pt_dir = fx.join("preference_transformer/human_label/hopper-medium-replay-v2");
    let Detected::Labels(f) = inspect::detect(&pt_dir).unwrap() else {
        panic!()
    };
    let pt = labels::import(&f, &Default::default()).unwrap();
    assert_eq!(set.merge(&pt).unwrap(), 0);
    let r = diagnose(&set, None, &Options::default()).unwrap();
    assert_eq!(r.groups.len(), 3);
    assert_eq!(r.groups[2].name, "pt-human");
    assert_eq!(r.groups[2].compared, 0);
    assert_eq!(r.groups[2].agreement, None);
    assert_eq!(r.set.pairs, 2500);
}
