use super::*;
use cover_graph::{random_grid, rewire_communication, CommNetwork, PhysicalNetwork};

/// A random grid of `nn` nodes (mean degree 3, `seed`) and a
/// communication network at `similarity` (`comm_seed`).
fn networks(
    nn: usize,
    similarity: f64,
    seed: u64,
    comm_seed: u64,
) -> (PhysicalNetwork, CommNetwork) {
    let pl = random_grid(nn, 3.0, seed);
    let cl = rewire_communication(nn, &pl, similarity, comm_seed);
    (
        PhysicalNetwork::from_edges(nn, &pl, false).unwrap(),
        CommNetwork::from_edges(nn, &cl).unwrap(),
    )
}

/// Merges under a cap never lift an agent above it, never raise the
/// total and keep the cover valid.
#[test]
fn capped_merges_respect_the_cap() {
    let mut binding = 0;
    for seed in 0..12u64 {
        let nn = 60;
        let (p, c) = networks(nn, 0.7, seed, 100 + seed);
        let problem = CoverProblem::new(&p, &c).unwrap();
        let sets = PairMerge::default()
            .solve(&problem)
            .unwrap()
            .info
            .phase1_sets
            .unwrap();
        let start = Cover::from_sets(nn, sets).unwrap();
        let max0 = start.d_all().iter().copied().max().unwrap();
        let mut free = start.clone();
        merge_phase(
            &mut free,
            &PairMergeSettings::default(),
            Cap::None,
            None,
            &mut SolveInfo::new("t"),
        );
        for cap in [max0 / 2, max0 - 2, max0 + 3] {
            let mut cover = start.clone();
            merge_phase(
                &mut cover,
                &PairMergeSettings::default(),
                Cap::Lift(cap),
                None,
                &mut SolveInfo::new("t"),
            );
            cover.compact();
            assert!(crate::validate(&problem, &cover).is_empty(), "seed {seed}");
            assert!(cover.total() <= start.total(), "seed {seed}");
            let limit = |v: usize| cap.max(start.d(v));
            assert!(
                (0..nn).all(|v| cover.d(v) <= limit(v)),
                "seed {seed}, cap {cap}"
            );
            if (0..nn).any(|v| free.d(v) > limit(v)) {
                binding += 1;
            }
        }
    }
    // the cap binds: without it some agent ends higher on some networks
    assert!(binding > 0, "no network exercises the cap");
}

/// After the relief and after merges, pruning only around the nodes
/// they mark gives what a whole prune gives, and capped merges started
/// around the nodes changed since the merge phase give what capped
/// merges over every node give.
#[test]
fn work_limited_to_what_changed_gives_the_same_covers() {
    // steps that the same step around no node at all gets wrong: the
    // marks are what makes those right
    let (mut prunes_matter, mut merges_matter, mut pruned_sets) = (0, 0, 0);
    let blind = vec![false; 80];
    for seed in 0..8u64 {
        let nn = 80;
        let (p, c) = networks(nn, 0.6 + 0.05 * seed as f64, seed, 300 + seed);
        let problem = CoverProblem::new(&p, &c).unwrap();
        let req = requirement_adjacency(nn, &problem.requirement_pairs());
        let sets = PairMerge::default()
            .solve(&problem)
            .unwrap()
            .info
            .phase1_sets
            .unwrap();
        let ms = PairMergeSettings::default();
        let mut cover = Cover::from_sets(nn, sets).unwrap();
        merge_phase(&mut cover, &ms, Cap::None, None, &mut SolveInfo::new("t"));
        cover.compact();
        let mut since = vec![false; nn];
        let merged = cover.clone();
        prune_near(&problem, &mut cover, None, Some(&mut since));
        // every set the prune changed (or removed) is marked
        let gone: Vec<&Vec<u32>> = merged
            .sets()
            .iter()
            .filter(|s| !cover.sets().contains(s))
            .collect();
        pruned_sets += gone.len();
        for s in gone
            .iter()
            .copied()
            .chain(cover.sets().iter().filter(|s| !merged.sets().contains(s)))
        {
            assert!(s.iter().all(|&v| since[v as usize]), "seed {seed}: {s:?}");
        }
        // a prune limited to `marks` against a whole one
        let mut check_prune = |cover: &mut Cover, marks: &[bool], what: &str| {
            let mut whole = cover.clone();
            let a = prune(&problem, &mut whole);
            let mut unmarked = cover.clone();
            prune_near(&problem, &mut unmarked, Some(&blind), None);
            prunes_matter += usize::from(unmarked != whole);
            let b = prune_near(&problem, cover, Some(marks), None);
            assert_eq!(*cover, whole, "seed {seed}, {what}");
            assert_eq!(a, b, "seed {seed}, {what}");
        };
        for objective in [CoverObjective::Max, CoverObjective::Mix(0.8)] {
            let mut relieved = cover.clone();
            let mut since = since.clone();
            let touched = relieve_worst(&problem, &req, &mut relieved, true, objective);
            relieved.compact();
            let mut marked = relieved.clone();
            prune_near(&problem, &mut marked, Some(&touched), Some(&mut since));
            check_prune(&mut relieved, &touched, "relief");
            assert_eq!(marked, relieved);
            since.iter_mut().zip(&touched).for_each(|(s, t)| *s |= t);
            // merges capped at the worst agent
            let cap = Cap::Lift(worst(&relieved));
            let mut whole = relieved.clone();
            merge_phase(&mut whole, &ms, cap, None, &mut SolveInfo::new("t"));
            let mut unmarked = relieved.clone();
            merge_phase(
                &mut unmarked,
                &ms,
                cap,
                Some(&blind),
                &mut SolveInfo::new("t"),
            );
            merges_matter += usize::from(unmarked != whole);
            let info = &mut SolveInfo::new("t");
            let touched = merge_phase(&mut relieved, &ms, cap, Some(&since), info);
            assert_eq!(relieved, whole, "seed {seed}, {objective:?}, capped merges");
            relieved.compact();
            check_prune(&mut relieved, &touched, "capped merges");
        }
    }
    assert!(pruned_sets > 0, "the first prunes changed nothing");
    assert!(prunes_matter > 0, "no prune here depends on the marks");
    assert!(
        merges_matter > 0,
        "no merge phase here depends on the marks"
    );
}

/// The change of the total counted without the union is the one
/// counted over it, also across the wrap of the count generations.
#[test]
fn total_delta_is_the_merge_delta_by_the_total() {
    let mut checked = 0;
    let mut counts = SetCounts {
        generation: u32::MAX - 5,
        ..SetCounts::default()
    };
    let mut other = SetCounts::default();
    let (mut union, mut inside) = (Vec::new(), Vec::new());
    for seed in 0..4u64 {
        let nn = 60;
        let (p, c) = networks(nn, 0.7, seed, 400 + seed);
        let problem = CoverProblem::new(&p, &c).unwrap();
        let sol = PairMerge::default().solve(&problem).unwrap();
        let phase1 = Cover::from_sets(nn, sol.info.phase1_sets.unwrap()).unwrap();
        for cover in [&phase1, &sol.cover] {
            for i in 0..nn {
                let ps = cover.memberships(i);
                for (x, &a) in ps.iter().enumerate() {
                    for &b in &ps[x + 1..] {
                        let (sa, sb) = (cover.set(a as usize), cover.set(b as usize));
                        union_into(sa, sb, &mut union);
                        let want = merge_delta(
                            cover,
                            &union,
                            CoverObjective::Total,
                            (&mut other, &mut inside),
                        );
                        let (size, got) = total_delta(cover, sa, sb, &mut counts);
                        assert_eq!(size, union.len(), "seed {seed}, sets {a} {b}");
                        assert!((got - want).abs() < 0.5, "seed {seed}: {got} vs {want}");
                        checked += 1;
                    }
                }
            }
        }
    }
    assert!(
        counts.generation < u32::MAX / 2,
        "the generations did not wrap"
    );
    assert!(checked > 100, "only {checked} pairs");
}

/// A rebuild is accepted exactly when it keeps every agent below
/// `dmax`: at the largest `D` it makes it fails, one above it gives
/// the same sets.
#[test]
fn rebuilds_stop_at_the_first_agent_they_lift_to_the_maximum() {
    let mut checked = 0;
    for seed in 0..6u64 {
        let nn = 50;
        let (p, c) = networks(nn, 0.7, seed, 200 + seed);
        let problem = CoverProblem::new(&p, &c).unwrap();
        let cover = PairMerge::default().solve(&problem).unwrap().cover;
        let req = requirement_adjacency(nn, &problem.requirement_pairs());
        let mut sc = SteinerScratch::new(nn);
        let mut rs = RebuildScratch::default();
        let (mut out, mut again) = (FlatSets::default(), FlatSets::default());
        for q in 0..cover.sets().len() as u32 {
            rs.prepare(&req, &cover, q);
            for &u in cover.set(q as usize) {
                let free = usize::MAX / 4;
                let rebuild = |dmax, rs: &mut RebuildScratch, sc: &mut _, out: &mut _| {
                    rebuild_avoiding(&c, &cover, q, u, dmax, i64::MAX, (sc, rs), out)
                };
                if !rebuild(free, &mut rs, &mut sc, &mut out) {
                    continue;
                }
                // the largest D the rebuild makes, counted here
                let set = cover.set(q as usize);
                let top = (0..nn as u32)
                    .filter(|v| set.contains(v) || out.iter().any(|s| s.contains(v)))
                    .map(|v| {
                        let without = if set.contains(&v) { set.len() } else { 0 };
                        let with: usize = out
                            .iter()
                            .filter(|s| s.contains(&v))
                            .map(<[u32]>::len)
                            .sum();
                        cover.d(v as usize) - without + with
                    })
                    .max()
                    .unwrap();
                assert!(
                    !rebuild(top, &mut rs, &mut sc, &mut again),
                    "seed {seed}, set {q}, node {u}"
                );
                assert!(
                    rebuild(top + 1, &mut rs, &mut sc, &mut again),
                    "seed {seed}, set {q}, node {u}"
                );
                assert!(again.iter().eq(out.iter()), "seed {seed}");
                assert!(rs.change.iter().all(|&x| x == 0) && rs.touched.is_empty());
                checked += 1;
            }
        }
    }
    assert!(checked > 100, "only {checked} rebuilds");
}
