//! The validity checks of MODEL.md §2 on the cases mutation testing found
//! untested (`docs/testing.md`): covers of the wrong size, ids beyond the
//! network, the violations' messages and what `prune` reports.

use cover_graph::{CommNetwork, EdgeList, PhysicalNetwork};
use cover_solver::{prune, validate, Cover, CoverProblem, PruneReport, Violation};

fn path3() -> (PhysicalNetwork, CommNetwork) {
    let e = EdgeList {
        edges: vec![(0, 1), (1, 2)],
    };
    (
        PhysicalNetwork::from_edges(3, &e, false).unwrap(),
        CommNetwork::from_edges(3, &e).unwrap(),
    )
}

#[test]
fn a_cover_of_fewer_nodes_leaves_the_rest_uncovered() {
    let (p, c) = path3();
    let pr = CoverProblem::new(&p, &c).unwrap();
    // a cover made for the first two nodes only
    let small = Cover::from_sets(2, vec![vec![0, 1]]).unwrap();
    let v = validate(&pr, &small);
    assert!(v.contains(&Violation::Uncovered { node: 2 }), "{v:?}");
    // node 1 needs 2, which its sets lack
    assert!(
        v.contains(&Violation::MissingNeighbor {
            node: 1,
            neighbor: 2
        }),
        "{v:?}"
    );
}

#[test]
fn an_id_beyond_the_network_is_a_violation_not_a_panic() {
    let (p, c) = path3();
    let pr = CoverProblem::new(&p, &c).unwrap();
    // a cover of four nodes on a three-node network: id 3 exists nowhere
    let big = Cover::from_sets(4, vec![vec![0, 1, 2], vec![2, 3]]).unwrap();
    let v = validate(&pr, &big);
    assert_eq!(v, vec![Violation::Disconnected { set: 1 }]);
}

#[test]
fn violations_read_as_the_model_states_them() {
    assert_eq!(
        Violation::Uncovered { node: 4 }.to_string(),
        "node 4 is in no cover set"
    );
    assert_eq!(
        Violation::Disconnected { set: 2 }.to_string(),
        "cover set 2 is not connected in the communication network"
    );
    assert_eq!(
        Violation::MissingNeighbor {
            node: 1,
            neighbor: 7
        }
        .to_string(),
        "node 1 needs its physical neighbour 7, which none of its sets contains"
    );
}

#[test]
fn prune_reports_what_it_did() {
    let (p, c) = path3();
    let pr = CoverProblem::new(&p, &c).unwrap();
    // {0, 1} lies inside {0, 1, 2}: deleted in the first pass; a second
    // pass finds nothing (no node of {0, 1, 2} can go: node 1 needs both
    // neighbours)
    let mut cover = Cover::from_sets(3, vec![vec![0, 1], vec![0, 1, 2]]).unwrap();
    let r = prune(&pr, &mut cover);
    assert_eq!(
        r,
        PruneReport {
            sets_deleted: 1,
            nodes_deleted: 0,
            passes: 2
        }
    );
    assert_eq!(cover.sets(), &[vec![0, 1, 2]]);
    // node deletions are counted: on the path 0-1-2-3 with the physical
    // couplings 0-1 and 2-3, node 2 is not needed in {0, 1, 2}
    let path4 = EdgeList {
        edges: vec![(0, 1), (1, 2), (2, 3)],
    };
    let c4 = CommNetwork::from_edges(4, &path4).unwrap();
    let e = EdgeList {
        edges: vec![(0, 1), (2, 3)],
    };
    let p2 = PhysicalNetwork::from_edges(4, &e, false).unwrap();
    let pr2 = CoverProblem::new(&p2, &c4).unwrap();
    let mut cover = Cover::from_sets(4, vec![vec![0, 1, 2], vec![2, 3]]).unwrap();
    let r = prune(&pr2, &mut cover);
    assert_eq!(
        r,
        PruneReport {
            sets_deleted: 0,
            nodes_deleted: 1,
            passes: 2
        }
    );
    assert_eq!(cover.sets(), &[vec![0, 1], vec![2, 3]]);
    assert!(validate(&pr2, &cover).is_empty());
}
