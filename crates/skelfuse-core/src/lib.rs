//! skelfuse-core: everything that needs no deep-learning framework.
//!
//! - [`layout`]: joint layouts as data (names, bones, mirror pairs, wrists).
//! - [`sequence`]: skeleton sequences (frames x joints x dims plus confidence) and clips.
//! - [`geometry`]: camera projection and moving hand-centred hands into the body's frame.
//! - [`normalize`]: normalization statistics fitted on training clips.
//! - [`resize`]: bilinear resize equal to PyTorch's `F.interpolate(align_corners=False)`.
//! - [`encode`]: the skeleton-to-image encoding and every fusion variant.
//! - [`graph_input`]: MMAction2's skeleton preprocessing (uniform frame sampling,
//!   PreNormalize2D/3D) as options of the graph encodings.
//! - [`synth`]: the synthetic assembly dataset.
//! - [`segmentation`]: per-frame labels as segments, and the temporal segmentation metrics
//!   (MoF, edit, F1@k, detection delay) as MS-TCN defines them.

pub mod encode;
pub mod error;
pub mod geometry;
pub mod graph_input;
pub mod hands_file;
pub mod io;
pub mod layout;
pub mod normalize;
pub mod pose_file;
pub mod resize;
pub mod segmentation;
pub mod sequence;
pub mod synth;
pub mod testing;

pub use error::{CoreError, Result};
pub use layout::{Layout, LayoutId, LayoutKind, Side};
pub use sequence::{Clip, CoordSpace, LengthUnit, Part, Sequence};
