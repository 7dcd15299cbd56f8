//! Skeleton graphs for the graph convolution models ([`crate::models::gcn`]), built as MMAction2 1.2's
//! `Graph` builds them (`mmaction/models/utils/graph.py`), so that its checkpoints and its
//! numbers carry over.
//!
//! A graph is its joints, its edges directed towards a centre joint (MMAction2's `inward`), and
//! that centre. [`Graph::of_layout`] gives:
//! - `ntu_25`, `coco_17` and `openpose_coco_18`: MMAction2's `nturgb+d`, `coco` and `openpose`
//!   graphs exactly (edges, directions, centre). Two of them differ from the layouts' own
//!   bones, which follow their sensors' SDKs: MMAction2 joins NTU's thumbs to the hands (the
//!   Kinect SDK, to the wrists), and OpenPose COCO-18's hips to the shoulders (OpenPose, to the
//!   neck).
//! - every other layout, built-in or user-defined: its bones, directed towards its root joint.
//!
//! [`Graph::fused`] joins a body and both hands in one graph: the body's joints, then the left
//! hand's, then the right hand's (the order of [`FusedGraph`]), each hand's wrist joined to the
//! body's wrist on its side, the body's centre the centre.
//!
//! [`Graph::adjacency`] gives the `(K, V, V)` matrices of a mode: `spatial` (K = 3: the
//! identity, inward and outward edges, each column-normalized) and `stgcn_spatial` (ST-GCN's
//! partition by hop distance from the centre: K = 1 + 2 * max_hop). As in MMAction2, hop
//! distances are counted only up to `max_hop` (farther pairs are infinitely far), which is what
//! decides `stgcn_spatial`'s closer and farther partitions.

use crate::error::{NnError, Result};
use serde::{Deserialize, Serialize};
use skelfuse_core::layout::{LayoutId, LayoutKind, Side};

/// How a graph's adjacency is split into subsets (MMAction2's `Graph` modes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraphMode {
    /// The identity, inward and outward edges (ST-GCN++, AAGCN).
    Spatial,
    /// ST-GCN's spatial partition: the root, the closer and the farther neighbours per hop.
    StgcnSpatial,
}

impl GraphMode {
    pub const NAMES: &'static [&'static str] = &["spatial", "stgcn_spatial"];

    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "spatial" => Ok(Self::Spatial),
            "stgcn_spatial" => Ok(Self::StgcnSpatial),
            other => Err(NnError::Config(format!("unknown graph mode {other:?}; valid: {}", Self::NAMES.join(", ")))),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Spatial => "spatial",
            Self::StgcnSpatial => "stgcn_spatial",
        }
    }
}

impl std::fmt::Display for GraphMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A skeleton graph: `num_node` joints, `inward` edges `(from, to)` pointing towards `center`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Graph {
    pub num_node: usize,
    pub inward: Vec<(usize, usize)>,
    pub center: usize,
    /// What it was built from, for messages (`ntu_25`, `mediapipe_pose_33+mediapipe_hand_21`).
    pub name: String,
}

/// Where a fused graph's parts sit among its joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FusedGraph {
    pub body_joints: usize,
    pub hand_joints: usize,
}

impl FusedGraph {
    /// The first joint of the body (0), the left hand and the right hand.
    pub fn offsets(&self) -> [usize; 3] {
        [0, self.body_joints, self.body_joints + self.hand_joints]
    }
}

/// MMAction2's `nturgb+d` inward edges, 1-based as it writes them.
const NTU_INWARD_1: [(usize, usize); 24] = [
    (1, 2),
    (2, 21),
    (3, 21),
    (4, 3),
    (5, 21),
    (6, 5),
    (7, 6),
    (8, 7),
    (9, 21),
    (10, 9),
    (11, 10),
    (12, 11),
    (13, 1),
    (14, 13),
    (15, 14),
    (16, 15),
    (17, 1),
    (18, 17),
    (19, 18),
    (20, 19),
    (22, 8),
    (23, 8),
    (24, 12),
    (25, 12),
];

const COCO_INWARD: [(usize, usize); 16] =
    [(15, 13), (13, 11), (16, 14), (14, 12), (11, 5), (12, 6), (9, 7), (7, 5), (10, 8), (8, 6), (5, 0), (6, 0), (1, 0), (3, 1), (2, 0), (4, 2)];

const OPENPOSE_INWARD: [(usize, usize); 17] =
    [(4, 3), (3, 2), (7, 6), (6, 5), (13, 12), (12, 11), (10, 9), (9, 8), (11, 5), (8, 2), (5, 1), (2, 1), (0, 1), (15, 0), (14, 0), (17, 15), (16, 14)];

impl Graph {
    /// The graph of one layout (see the module docs).
    pub fn of_layout(id: LayoutId) -> Result<Self> {
        let name = id.as_str().to_string();
        let (num_node, inward, center) = match id {
            LayoutId::Ntu25 => (25, NTU_INWARD_1.iter().map(|&(i, j)| (i - 1, j - 1)).collect(), 20),
            LayoutId::Coco17 => (17, COCO_INWARD.to_vec(), 0),
            LayoutId::OpenPoseCoco18 => (18, OPENPOSE_INWARD.to_vec(), 1),
            other => {
                let l = other.layout();
                return Self::from_edges(&name, l.num_joints(), &l.bones(), l.root());
            }
        };
        Ok(Self { num_node, inward, center, name })
    }

    /// A body layout and a hand layout in one graph (see the module docs).
    pub fn fused(body: LayoutId, hand: LayoutId) -> Result<(Self, FusedGraph)> {
        let (b, h) = (body.layout(), hand.layout());
        if b.kind != LayoutKind::Body {
            return Err(NnError::Config(format!("{} is not a body layout; a fused graph joins a body layout's wrists to the hands", body.as_str())));
        }
        if h.kind != LayoutKind::Hand {
            return Err(NnError::Config(format!("{} is not a hand layout", hand.as_str())));
        }
        let (Some(lw), Some(rw)) = (b.wrist(Side::Left), b.wrist(Side::Right)) else {
            return Err(NnError::Config(format!("{} names no wrists to join the hands to", body.as_str())));
        };
        let Some(hw) = h.hand_wrist else {
            return Err(NnError::Config(format!("{} names no wrist joint to join to the body", hand.as_str())));
        };
        let body_graph = Self::of_layout(body)?;
        let parts = FusedGraph { body_joints: b.num_joints(), hand_joints: h.num_joints() };
        let [_, left, right] = parts.offsets();
        let mut edges: Vec<(usize, usize)> = body_graph.inward.clone();
        for (offset, wrist) in [(left, lw), (right, rw)] {
            edges.extend(h.bones().into_iter().map(|(p, c)| (p + offset, c + offset)));
            edges.push((hw + offset, wrist));
        }
        let name = format!("{}+{}", body.as_str(), hand.as_str());
        // Directed towards the centre again: the body's own edges keep their directions.
        Ok((Self::from_edges(&name, b.num_joints() + 2 * h.num_joints(), &edges, body_graph.center)?, parts))
    }

    /// A graph of `num_node` joints and the undirected `edges`, each directed towards `center`
    /// (from the joint farther from it); refused where there are no edges or where a joint is
    /// not connected to the centre.
    pub fn from_edges(name: &str, num_node: usize, edges: &[(usize, usize)], center: usize) -> Result<Self> {
        if edges.is_empty() {
            return Err(NnError::Config(format!("layout {name} has no bones: a graph model needs its joints connected")));
        }
        if let Some(&(i, j)) = edges.iter().find(|&&(i, j)| i >= num_node || j >= num_node || i == j) {
            return Err(NnError::Config(format!("layout {name}: bone ({i}, {j}) is not between two of its {num_node} joints")));
        }
        let dist = distances(num_node, edges, center);
        if let Some(lost) = dist.iter().position(|d| d.is_none()) {
            return Err(NnError::Config(format!("layout {name}: joint {lost} is not connected to the centre joint {center}")));
        }
        let inward = edges.iter().map(|&(i, j)| if dist[i] >= dist[j] { (i, j) } else { (j, i) }).collect();
        Ok(Self { num_node, inward, center, name: name.to_string() })
    }

    /// Hop distances between every pair, counted up to `max_hop` (None beyond), `[i][j]`.
    fn hop_distance(&self, max_hop: usize) -> Vec<Vec<Option<usize>>> {
        let n = self.num_node;
        let mut adj = vec![vec![false; n]; n];
        for &(i, j) in &self.inward {
            adj[i][j] = true;
            adj[j][i] = true;
        }
        (0..n)
            .map(|s| {
                let mut d = vec![None; n];
                d[s] = Some(0);
                let mut frontier = vec![s];
                for hop in 1..=max_hop {
                    let mut next = Vec::new();
                    for &u in &frontier {
                        for v in 0..n {
                            if adj[u][v] && d[v].is_none() {
                                d[v] = Some(hop);
                                next.push(v);
                            }
                        }
                    }
                    frontier = next;
                }
                d
            })
            .collect()
    }

    /// The adjacency subsets of `mode`, `[K][V][V]` row-major in one vector, and K.
    pub fn adjacency(&self, mode: GraphMode, max_hop: usize) -> (Vec<f32>, usize) {
        let n = self.num_node;
        let mats: Vec<Vec<f64>> = match mode {
            GraphMode::Spatial => {
                let mut id = vec![0.0; n * n];
                for i in 0..n {
                    id[i * n + i] = 1.0;
                }
                // edge2mat: A[j, i] = 1 for an edge i -> j.
                let mut inward = vec![0.0; n * n];
                let mut outward = vec![0.0; n * n];
                for &(i, j) in &self.inward {
                    inward[j * n + i] = 1.0;
                    outward[i * n + j] = 1.0;
                }
                vec![id, normalize_columns(&inward, n), normalize_columns(&outward, n)]
            }
            GraphMode::StgcnSpatial => {
                let hop = self.hop_distance(max_hop);
                let mut adj = vec![0.0; n * n];
                for i in 0..n {
                    for j in 0..n {
                        if hop[i][j].is_some() {
                            adj[i * n + j] = 1.0;
                        }
                    }
                }
                let norm = normalize_columns(&adj, n);
                // Farther than max_hop from the centre is infinitely far (as MMAction2's inf):
                // None is the largest distance here.
                let to_center = |k: usize| hop[k][self.center].unwrap_or(usize::MAX);
                let mut out = Vec::new();
                for h in 0..=max_hop {
                    let mut close = vec![0.0; n * n];
                    let mut further = vec![0.0; n * n];
                    for i in 0..n {
                        for j in 0..n {
                            if hop[j][i] == Some(h) {
                                if to_center(j) >= to_center(i) {
                                    close[j * n + i] = norm[j * n + i];
                                } else {
                                    further[j * n + i] = norm[j * n + i];
                                }
                            }
                        }
                    }
                    out.push(close);
                    if h > 0 {
                        out.push(further);
                    }
                }
                out
            }
        };
        let k = mats.len();
        (mats.into_iter().flatten().map(|v| v as f32).collect(), k)
    }
}

/// Each column scaled by one over its sum (columns summing to 0 stay 0): MMAction2's
/// `normalize_digraph`.
fn normalize_columns(a: &[f64], n: usize) -> Vec<f64> {
    let mut out = a.to_vec();
    for c in 0..n {
        let s: f64 = (0..n).map(|r| a[r * n + c]).sum();
        if s > 0.0 {
            for r in 0..n {
                out[r * n + c] = a[r * n + c] / s;
            }
        }
    }
    out
}

/// Hop distance of every joint from `from` over the undirected `edges` (None: not connected).
fn distances(n: usize, edges: &[(usize, usize)], from: usize) -> Vec<Option<usize>> {
    let mut d = vec![None; n];
    if from >= n {
        return d;
    }
    d[from] = Some(0);
    let mut frontier = vec![from];
    let mut hop = 0;
    while !frontier.is_empty() {
        hop += 1;
        let mut next = Vec::new();
        for &u in &frontier {
            for &(i, j) in edges {
                for (a, b) in [(i, j), (j, i)] {
                    if a == u && d[b].is_none() {
                        d[b] = Some(hop);
                        next.push(b);
                    }
                }
            }
        }
        frontier = next;
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    fn undirected(g: &Graph) -> std::collections::BTreeSet<(usize, usize)> {
        g.inward.iter().map(|&(i, j)| (i.min(j), i.max(j))).collect()
    }

    #[test]
    fn coco_bones_are_mmaction2s_coco_graph_and_the_others_differ_where_documented() {
        // coco_17's own bones, directed to the nose, are MMAction2's coco graph.
        let l = LayoutId::Coco17.layout();
        let from_bones = Graph::from_edges("coco_17", 17, &l.bones(), 0).unwrap();
        let mm = Graph::of_layout(LayoutId::Coco17).unwrap();
        let mut a = from_bones.inward.clone();
        let mut b = mm.inward.clone();
        a.sort();
        b.sort();
        assert_eq!(a, b);
        // ntu_25: the thumbs (22, 24) hang from the hands (7, 11) in MMAction2's graph.
        let ntu = Graph::of_layout(LayoutId::Ntu25).unwrap();
        assert!(undirected(&ntu).contains(&(7, 22)) && undirected(&ntu).contains(&(11, 24)));
        assert_eq!(LayoutId::Ntu25.layout().parent(22), Some(6));
        // openpose_coco_18: the hips (8, 11) join the shoulders (2, 5).
        let op = Graph::of_layout(LayoutId::OpenPoseCoco18).unwrap();
        assert!(undirected(&op).contains(&(2, 8)) && undirected(&op).contains(&(5, 11)));
    }

    #[test]
    fn every_edge_points_towards_the_centre() {
        for id in LayoutId::ALL {
            let g = Graph::of_layout(id).unwrap();
            assert_eq!(g.inward.len(), g.num_node - 1, "{}: a tree", g.name);
            let d = distances(g.num_node, &g.inward, g.center);
            for &(i, j) in &g.inward {
                assert_eq!(d[i].unwrap(), d[j].unwrap() + 1, "{}: {i} -> {j}", g.name);
            }
        }
    }

    #[test]
    fn spatial_columns_sum_to_one_and_stgcn_spatial_partitions_the_one_hop_neighbourhood() {
        let g = Graph::of_layout(LayoutId::Coco17).unwrap();
        let n = g.num_node;
        let (a, k) = g.adjacency(GraphMode::Spatial, 1);
        assert_eq!(k, 3);
        // Inward: a joint's column sums to 1 where an edge leaves it (every joint but the centre).
        for c in 0..n {
            let s: f32 = (0..n).map(|r| a[n * n + r * n + c]).sum();
            assert!((s - if c == g.center { 0.0 } else { 1.0 }).abs() < 1e-6, "column {c}: {s}");
        }
        let (b, k) = g.adjacency(GraphMode::StgcnSpatial, 1);
        assert_eq!(k, 3);
        // The three subsets add up to the normalized one-hop adjacency: each column sums to 1.
        for c in 0..n {
            let s: f32 = (0..3).flat_map(|s| (0..n).map(move |r| (s, r))).map(|(s, r)| b[s * n * n + r * n + c]).sum();
            assert!((s - 1.0).abs() < 1e-6, "column {c}: {s}");
        }
    }

    #[test]
    fn a_fused_graph_joins_each_hand_at_the_body_wrist_on_its_side() {
        let (g, parts) = Graph::fused(LayoutId::MediaPipePose33, LayoutId::MediaPipeHand21).unwrap();
        assert_eq!(g.num_node, 33 + 42);
        assert_eq!(parts.offsets(), [0, 33, 54]);
        let body = LayoutId::MediaPipePose33.layout();
        let e = undirected(&g);
        assert!(e.contains(&(body.wrist(Side::Left).unwrap(), 33)));
        assert!(e.contains(&(body.wrist(Side::Right).unwrap(), 54)));
        assert_eq!(g.inward.len(), g.num_node - 1);
        assert_eq!(g.center, Graph::of_layout(LayoutId::MediaPipePose33).unwrap().center);
        let err = Graph::fused(LayoutId::MediaPipeHand21, LayoutId::MediaPipeHand21).unwrap_err().to_string();
        assert!(err.contains("not a body layout"), "{err}");
    }

    #[test]
    fn a_layout_without_bones_or_with_a_loose_joint_is_refused() {
        let err = Graph::from_edges("dots", 3, &[], 0).unwrap_err().to_string();
        assert!(err.contains("no bones"), "{err}");
        let err = Graph::from_edges("split", 4, &[(0, 1), (2, 3)], 0).unwrap_err().to_string();
        assert!(err.contains("joint 2 is not connected"), "{err}");
    }
}
