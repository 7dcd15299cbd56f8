//! Graph convolution networks on skeleton sequences, as MMAction2 1.2 builds them, with its
//! parameter names (`backbone.*`, `cls_head.*`), so that its state dicts load by name:
//! - `stgcn`: MMAction2's `STGCN` as its ST-GCN configs use it (graph mode `stgcn_spatial`,
//!   `gcn_adaptive='importance'`, `unit_tcn`, data batch norm over joints and channels, `VC`);
//! - `stgcn++`: `STGCN` with `gcn_adaptive='init'`, `gcn_with_res=True`, `tcn_type='mstcn'`
//!   (graph mode `spatial`);
//! - `aagcn`: `AAGCN` (adaptive graph, spatial, temporal and channel attention; graph mode
//!   `spatial`, data batch norm over persons, joints and channels, `MVC`);
//!
//! each with `GCNHead` (mean over time, joints and persons, then one linear layer). The graph
//! is a [`crate::models::graph::Graph`].
//!
//! # Shapes
//! Input `[N, M, T, V, C]` (clips, persons, frames, joints, coordinates), output `[N, classes]`
//! logits. `aagcn` needs M equal to the model's persons (its data batch norm spans them).
//! Ten stages with 64, 128 and 256 channels, time halved at stages 5 and 8 (MMAction2's
//! defaults): T must be at least 4.

use crate::error::{NnError, Result};
use crate::models::graph::{Graph, GraphMode};
use tch::nn::{self, ModuleT};
use tch::Tensor;

pub use crate::models::settings::GraphArch;

/// A graph model's configuration (MMAction2's backbone arguments that skelfuse sets).
#[derive(Debug, Clone, PartialEq)]
pub struct GcnConfig {
    pub arch: GraphArch,
    /// Coordinates per joint (C).
    pub in_channels: i64,
    pub num_classes: i64,
    /// Persons per clip (M); `aagcn`'s data batch norm spans them.
    pub num_person: i64,
    pub mode: GraphMode,
    pub max_hop: usize,
    pub base_channels: i64,
    pub num_stages: usize,
    pub inflate_stages: Vec<usize>,
    pub down_stages: Vec<usize>,
    /// Dropout before the head's linear layer.
    pub dropout: f64,
}

impl GcnConfig {
    /// MMAction2's defaults for `arch`.
    pub fn new(arch: GraphArch, in_channels: i64, num_classes: i64, num_person: i64) -> Self {
        Self {
            arch,
            in_channels,
            num_classes,
            num_person,
            mode: arch.default_mode(),
            max_hop: 1,
            base_channels: 64,
            num_stages: 10,
            inflate_stages: vec![5, 8],
            down_stages: vec![5, 8],
            dropout: 0.0,
        }
    }

    /// How many times the stages halve the time axis.
    pub fn time_stride(&self) -> i64 {
        1 << (2..=self.num_stages).filter(|i| self.down_stages.contains(i)).count()
    }
}

fn bn2d(p: nn::Path, c: i64) -> nn::BatchNorm {
    nn::batch_norm2d(p, c, Default::default())
}

fn conv1x1(p: nn::Path, cin: i64, cout: i64) -> nn::Conv2D {
    nn::conv2d(p, cin, cout, 1, Default::default())
}

/// A `(k, 1)` convolution over time.
fn conv_t(p: nn::Path, cin: i64, cout: i64, k: i64, stride: i64, dilation: i64) -> nn::Conv<[i64; 2]> {
    let pad = (k + (k - 1) * (dilation - 1) - 1) / 2;
    nn::conv(p, cin, cout, [k, 1], nn::ConvConfigND { stride: [stride, 1], padding: [pad, 0], dilation: [dilation, 1], ..Default::default() })
}

/// MMAction2's `unit_tcn`: a temporal convolution and batch norm (none where `norm` is false).
#[derive(Debug)]
struct UnitTcn {
    conv: nn::Conv<[i64; 2]>,
    bn: Option<nn::BatchNorm>,
}

impl UnitTcn {
    fn new(p: &nn::Path, cin: i64, cout: i64, k: i64, stride: i64, dilation: i64, norm: bool) -> Self {
        Self { conv: conv_t(p / "conv", cin, cout, k, stride, dilation), bn: norm.then(|| bn2d(p / "bn", cout)) }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let y = x.apply(&self.conv);
        match &self.bn {
            Some(b) => y.apply_t(b, train),
            None => y,
        }
    }
}

/// One branch of `mstcn`.
#[derive(Debug)]
enum Branch {
    /// 1x1 convolution, batch norm, ReLU, a dilated `(3, 1)` convolution.
    Dilated(nn::Conv2D, nn::BatchNorm, Box<UnitTcn>),
    /// 1x1 convolution, batch norm, ReLU, max pooling over 3 frames.
    Max(nn::Conv2D, nn::BatchNorm, i64),
    /// A strided 1x1 convolution.
    Plain(nn::Conv<[i64; 2]>),
}

/// MMAction2's `mstcn` with its default branches `(3,1) (3,2) (3,3) (3,4) max 1x1`.
#[derive(Debug)]
struct MsTcn {
    branches: Vec<Branch>,
    transform_bn: nn::BatchNorm,
    transform_conv: nn::Conv2D,
    bn: nn::BatchNorm,
}

impl MsTcn {
    fn new(p: &nn::Path, cin: i64, cout: i64, stride: i64) -> Self {
        let n = 6;
        let mid = cout / n;
        let rem = cout - mid * (n - 1);
        let b = p / "branches";
        let mut branches = Vec::new();
        for i in 0..n {
            let c = if i == 0 { rem } else { mid };
            let q = &b / i;
            branches.push(match i {
                0..=3 => Branch::Dilated(conv1x1(&q / "0", cin, c), bn2d(&q / "1", c), Box::new(UnitTcn::new(&(&q / "3"), c, c, 3, stride, i + 1, false))),
                4 => Branch::Max(conv1x1(&q / "0", cin, c), bn2d(&q / "1", c), stride),
                _ => Branch::Plain(nn::conv(&q, cin, c, [1, 1], nn::ConvConfigND { stride: [stride, 1], ..Default::default() })),
            });
        }
        let tin = mid * (n - 1) + rem;
        let t = p / "transform";
        Self { branches, transform_bn: bn2d(&t / "0", tin), transform_conv: conv1x1(&t / "2", tin, cout), bn: bn2d(p / "bn", cout) }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let outs: Vec<Tensor> = self
            .branches
            .iter()
            .map(|b| match b {
                Branch::Dilated(c, bn, tcn) => tcn.forward_t(&x.apply(c).apply_t(bn, train).relu(), train),
                Branch::Max(c, bn, stride) => x.apply(c).apply_t(bn, train).relu().max_pool2d([3, 1], [*stride, 1], [1, 0], [1, 1], false),
                Branch::Plain(c) => x.apply(c),
            })
            .collect();
        Tensor::cat(&outs, 1).apply_t(&self.transform_bn, train).relu().apply(&self.transform_conv).apply_t(&self.bn, train)
    }
}

#[derive(Debug)]
enum Tcn {
    Unit(UnitTcn),
    Ms(MsTcn),
}

impl Tcn {
    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        match self {
            Tcn::Unit(t) => t.forward_t(x, train),
            Tcn::Ms(t) => t.forward_t(x, train),
        }
    }
}

/// How `unit_gcn` adapts its adjacency.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Adaptive {
    /// `A` is a parameter, learnt from the graph's (ST-GCN++).
    Init,
    /// `A` is fixed and multiplied by a learnt `PA` (ST-GCN).
    Importance,
}

/// MMAction2's `unit_gcn` with `conv_pos='pre'`.
#[derive(Debug)]
struct UnitGcn {
    adaptive: Adaptive,
    a: Tensor,
    pa: Option<Tensor>,
    conv: nn::Conv2D,
    bn: nn::BatchNorm,
    /// `with_res`: None where the residual is off; Some(None) for the identity.
    down: Option<Option<(nn::Conv2D, nn::BatchNorm)>>,
    subsets: i64,
}

impl UnitGcn {
    fn new(p: &nn::Path, cin: i64, cout: i64, a: &Tensor, adaptive: Adaptive, with_res: bool) -> Self {
        let subsets = a.size()[0];
        let (a_var, pa) = match adaptive {
            Adaptive::Init => (p.var_copy("A", a), None),
            Adaptive::Importance => {
                let buf = p.zeros_no_train("A", &a.size());
                let pa = p.var_copy("PA", &Tensor::ones_like(a));
                let mut b = buf.shallow_clone();
                tch::no_grad(|| b.copy_(a));
                (buf, Some(pa))
            }
        };
        let down = with_res.then(|| (cin != cout).then(|| (conv1x1(p / "down" / "0", cin, cout), bn2d(p / "down" / "1", cout))));
        Self { adaptive, a: a_var, pa, conv: conv1x1(p / "conv", cin, cout * subsets), bn: bn2d(p / "bn", cout), down, subsets }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let (n, t, v) = (x.size()[0], x.size()[2], x.size()[3]);
        let a = match (self.adaptive, &self.pa) {
            (Adaptive::Importance, Some(pa)) => &self.a * pa,
            _ => self.a.shallow_clone(),
        };
        let y = x.apply(&self.conv).view([n, self.subsets, -1, t, v]);
        let y = Tensor::einsum("nkctv,kvw->nctw", &[y, a], None::<i64>).contiguous().apply_t(&self.bn, train);
        match &self.down {
            None => y.relu(),
            Some(None) => (y + x).relu(),
            Some(Some((c, b))) => (y + x.apply(c).apply_t(b, train)).relu(),
        }
    }
}

/// MMAction2's `unit_aagcn` (adaptive, with attention).
#[derive(Debug)]
struct UnitAagcn {
    a: Tensor,
    alpha: Tensor,
    conv_a: Vec<nn::Conv2D>,
    conv_b: Vec<nn::Conv2D>,
    conv_d: Vec<nn::Conv2D>,
    conv_ta: nn::Conv1D,
    conv_sa: nn::Conv1D,
    fc1c: nn::Linear,
    fc2c: nn::Linear,
    down: Option<(nn::Conv2D, nn::BatchNorm)>,
    bn: nn::BatchNorm,
    inter: i64,
}

impl UnitAagcn {
    fn new(p: &nn::Path, cin: i64, cout: i64, a: &Tensor) -> Self {
        let subsets = a.size()[0];
        let joints = a.size()[2];
        let inter = cout / 4;
        let list = |name: &str, c: i64| (0..subsets).map(|i| conv1x1(p / name / i, cin, c)).collect::<Vec<_>>();
        let conv_d = list("conv_d", cout);
        let (conv_a, conv_b) = (list("conv_a", inter), list("conv_b", inter));
        let ker = if joints % 2 == 1 { joints } else { joints - 1 };
        Self {
            a: p.var_copy("A", a),
            alpha: p.zeros("alpha", &[1]),
            conv_a,
            conv_b,
            conv_d,
            conv_ta: nn::conv1d(p / "conv_ta", cout, 1, 9, nn::ConvConfig { padding: 4, ..Default::default() }),
            conv_sa: nn::conv1d(p / "conv_sa", cout, 1, ker, nn::ConvConfig { padding: (ker - 1) / 2, ..Default::default() }),
            fc1c: nn::linear(p / "fc1c", cout, cout / 2, Default::default()),
            fc2c: nn::linear(p / "fc2c", cout / 2, cout, Default::default()),
            down: (cin != cout).then(|| (conv1x1(p / "down" / "0", cin, cout), bn2d(p / "down" / "1", cout))),
            bn: bn2d(p / "bn", cout),
            inter,
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let s = x.size();
        let (n, c, t, v) = (s[0], s[1], s[2], s[3]);
        let mut y: Option<Tensor> = None;
        for i in 0..self.conv_d.len() {
            let a1 = x.apply(&self.conv_a[i]).permute([0, 3, 1, 2]).contiguous().view([n, v, self.inter * t]);
            let a2 = x.apply(&self.conv_b[i]).view([n, self.inter * t, v]);
            let scale = (self.inter * t) as f64;
            let a1 = (a1.matmul(&a2) / scale).tanh();
            let a1 = self.a.get(i as i64) + a1 * &self.alpha;
            let z = x.view([n, c * t, v]).matmul(&a1).view([n, c, t, v]).apply(&self.conv_d[i]);
            y = Some(match y {
                Some(y) => z + y,
                None => z,
            });
        }
        let res = match &self.down {
            Some((cv, b)) => x.apply(cv).apply_t(b, train),
            None => x.shallow_clone(),
        };
        let y = (y.expect("at least one subset").apply_t(&self.bn, train) + res).relu();
        // Spatial, then temporal, then channel attention, each added to what it weighs.
        let se = y.mean_dim(-2, false, None).apply(&self.conv_sa).sigmoid();
        let y = &y * se.unsqueeze(-2) + &y;
        let se = y.mean_dim(-1, false, None).apply(&self.conv_ta).sigmoid();
        let y = &y * se.unsqueeze(-1) + &y;
        let se = y.mean_dim(-1, false, None).mean_dim(-1, false, None).apply(&self.fc1c).relu().apply(&self.fc2c).sigmoid();
        &y * se.unsqueeze(-1).unsqueeze(-1) + &y
    }
}

#[derive(Debug)]
enum Gcn {
    Unit(Box<UnitGcn>),
    Aagcn(Box<UnitAagcn>),
}

/// One stage: graph convolution, temporal convolution, residual.
#[derive(Debug)]
struct Block {
    gcn: Gcn,
    tcn: Tcn,
    /// None: no residual; Some(None): the identity.
    residual: Option<Option<UnitTcn>>,
}

impl Block {
    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let g = match &self.gcn {
            Gcn::Unit(u) => u.forward_t(x, train),
            Gcn::Aagcn(u) => u.forward_t(x, train),
        };
        let y = self.tcn.forward_t(&g, train);
        match &self.residual {
            None => y.relu(),
            Some(None) => (y + x).relu(),
            Some(Some(r)) => (y + r.forward_t(x, train)).relu(),
        }
    }
}

/// ST-GCN, ST-GCN++ or AAGCN with its head.
#[derive(Debug)]
pub struct GcnNet {
    pub config: GcnConfig,
    data_bn: nn::BatchNorm,
    blocks: Vec<Block>,
    fc: nn::Linear,
    joints: i64,
}

impl GcnNet {
    /// The model on `graph` under `p` (its parameters at `p/backbone/...` and `p/cls_head/fc`).
    pub fn new(p: &nn::Path, config: GcnConfig, graph: &Graph) -> Result<Self> {
        if config.in_channels < 1 || config.num_classes < 1 || config.num_person < 1 {
            return Err(NnError::Config(format!("a graph model needs channels, classes and persons; got {config:?}")));
        }
        let (a, k) = graph.adjacency(config.mode, config.max_hop);
        let v = graph.num_node as i64;
        let a = Tensor::from_slice(&a).view([k as i64, v, v]).to_device(p.device());
        let bb = p / "backbone";
        let data_bn_size = match config.arch {
            GraphArch::Aagcn => config.num_person * config.in_channels * v,
            _ => config.in_channels * v,
        };
        let data_bn = nn::batch_norm1d(&bb / "data_bn", data_bn_size, Default::default());
        if config.arch == GraphArch::Aagcn {
            let buf = bb.zeros_no_train("A", &a.size());
            let mut b = buf.shallow_clone();
            tch::no_grad(|| b.copy_(&a));
        }
        let gp = &bb / "gcn";
        let make = |i: usize, cin: i64, cout: i64, stride: i64, residual: bool| -> Block {
            let q = &gp / i;
            let gcn = match config.arch {
                GraphArch::Stgcn => Gcn::Unit(Box::new(UnitGcn::new(&(&q / "gcn"), cin, cout, &a, Adaptive::Importance, false))),
                GraphArch::StgcnPlusPlus => Gcn::Unit(Box::new(UnitGcn::new(&(&q / "gcn"), cin, cout, &a, Adaptive::Init, true))),
                GraphArch::Aagcn => Gcn::Aagcn(Box::new(UnitAagcn::new(&(&q / "gcn"), cin, cout, &a))),
            };
            let tcn = match config.arch {
                GraphArch::StgcnPlusPlus => Tcn::Ms(MsTcn::new(&(&q / "tcn"), cout, cout, stride)),
                _ => Tcn::Unit(UnitTcn::new(&(&q / "tcn"), cout, cout, 9, stride, 1, true)),
            };
            let residual = residual.then(|| (cin != cout || stride != 1).then(|| UnitTcn::new(&(&q / "residual"), cin, cout, 1, stride, 1, true)));
            Block { gcn, tcn, residual }
        };
        let mut blocks = Vec::new();
        let mut base = config.base_channels;
        if config.in_channels != base {
            blocks.push(make(0, config.in_channels, base, 1, false));
        }
        let mut inflate_times = 0u32;
        for i in 2..=config.num_stages {
            let stride = 1 + i64::from(config.down_stages.contains(&i));
            let inflate = config.inflate_stages.contains(&i);
            let out = match config.arch {
                // STGCN: base * 2^inflations (ch_ratio 2).
                GraphArch::Stgcn | GraphArch::StgcnPlusPlus => {
                    inflate_times += u32::from(inflate);
                    config.base_channels * 2i64.pow(inflate_times)
                }
                GraphArch::Aagcn => base * (1 + i64::from(inflate)),
            };
            blocks.push(make(blocks.len(), base, out, stride, true));
            base = out;
        }
        let fc = nn::linear(p / "cls_head" / "fc", base, config.num_classes, Default::default());
        Ok(Self { config, data_bn, blocks, fc, joints: v })
    }

    /// Checks `x` is `[N, M, T, V, C]` for this model.
    pub fn check_input(&self, x: &[i64]) -> Result<()> {
        let c = &self.config;
        if x.len() != 5 {
            return Err(NnError::Config(format!("a graph model takes [clips, persons, frames, joints, coordinates]; got shape {x:?}")));
        }
        if x[3] != self.joints || x[4] != c.in_channels {
            return Err(NnError::Config(format!(
                "input of {} joints with {} coordinates for a graph of {} joints with {}",
                x[3], x[4], self.joints, c.in_channels
            )));
        }
        if c.arch == GraphArch::Aagcn && x[1] != c.num_person {
            return Err(NnError::Config(format!("aagcn was built for {} persons a clip; the input has {}", c.num_person, x[1])));
        }
        if x[2] < c.time_stride() {
            return Err(NnError::Config(format!(
                "{} frames: {} halves time {} times, so a sequence needs at least {} frames",
                x[2],
                c.arch,
                c.time_stride().trailing_zeros(),
                c.time_stride()
            )));
        }
        Ok(())
    }

    /// Pooled features `[N, channels]`.
    pub fn features_t(&self, x: &Tensor, train: bool) -> Tensor {
        let s = x.size();
        let (n, m, t, v, c) = (s[0], s[1], s[2], s[3], s[4]);
        // [N, M, T, V, C] -> [N, M, V, C, T], batch norm over (V, C) or (M, V, C) per frame.
        let y = x.permute([0, 1, 3, 4, 2]).contiguous();
        let y = match self.config.arch {
            GraphArch::Aagcn => y.view([n, m * v * c, t]),
            _ => y.view([n * m, v * c, t]),
        };
        let mut y = y.apply_t(&self.data_bn, train).view([n, m, v, c, t]).permute([0, 1, 3, 4, 2]).contiguous().view([n * m, c, t, v]);
        for b in &self.blocks {
            y = b.forward_t(&y, train);
        }
        // GCNHead: mean over time and joints, then over persons.
        let ch = y.size()[1];
        y.mean_dim([2, 3].as_slice(), false, None).view([n, m, ch]).mean_dim(1, false, None)
    }
}

impl ModuleT for GcnNet {
    fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        self.features_t(xs, train).dropout(self.config.dropout, train).apply(&self.fc)
    }
}

/// A graph model on its own variable store.
pub struct GcnModel {
    pub vs: nn::VarStore,
    pub net: GcnNet,
}

impl std::fmt::Debug for GcnModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "GcnModel({}, {} joints)", self.net.config.arch, self.net.joints)
    }
}

/// The head's weight in MMAction2's state dicts (its first dimension is the class count).
pub const HEAD_WEIGHT: &str = "cls_head.fc.weight";

impl GcnModel {
    /// A freshly initialized model (tch's layer defaults; seed with `tch::manual_seed`).
    pub fn new(config: GcnConfig, graph: &Graph, device: tch::Device) -> Result<Self> {
        let vs = nn::VarStore::new(device);
        let net = GcnNet::new(&vs.root(), config, graph)?;
        Ok(Self { vs, net })
    }

    /// Loads an MMAction2 state dict (`backbone.*`, `cls_head.fc.*`) already read from `path`
    /// (named in errors), by name, under [`crate::models::weights`]'s rules.
    pub fn load_read(&mut self, path: &std::path::Path, w: std::collections::BTreeMap<String, Tensor>) -> Result<crate::models::weights::LoadReport> {
        crate::models::weights::load_into(&self.vs, path, w, &|_| false, None)
    }

    /// Logits `[N, classes]` of `x` `[N, M, T, V, C]` (float32, on the model's device).
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        self.net.check_input(&x.size())?;
        Ok(self.net.forward_t(x, train))
    }
}

/// The class count of an MMAction2 state dict read from `path`.
pub fn classes_of(w: &std::collections::BTreeMap<String, Tensor>, path: &std::path::Path) -> Result<i64> {
    let head = w
        .get(HEAD_WEIGHT)
        .ok_or_else(|| NnError::File { path: path.to_path_buf(), msg: format!("no {HEAD_WEIGHT} tensor (an MMAction2 recognizer's state dict has one)") })?;
    Ok(head.size()[0])
}
