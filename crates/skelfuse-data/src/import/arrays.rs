//! Array recordings with frame-wise labels: one array per recording, in any joint layout
//! (built-in or a layout file), cut into clips by a label per frame or by a segments list.
//!
//! - Recordings: `INPUT/<recording>.npy` (any float or integer dtype, C or Fortran order as the
//!   header says) or `INPUT/<recording>.csv` (the same array as a table of numbers separated by
//!   commas, semicolons or blanks; a first row that is not numbers is a header). The axes
//!   ([`Axes`]): `t,j,c` (`[T, J, C]`, or `[T, J*C]` as a table), `cj,t` (`[C*J, T]`: every
//!   joint's x, then every joint's y, then z) or `jc,t` (`[J*C, T]`: x, y, z of joint 0, ...).
//! - Values: C is the view's dimensions (3 for `mm`/`m`, 2 for `px`/`normalized`), or one more
//!   for a confidence channel (0 = missing). A joint whose coordinates are all 0 is missing.
//!   NaN or infinite values are errors naming the frame and joint.
//! - Labels, persons and the split: [`super::labelled`].

use super::labelled::{import_labelled, Labelling};
use super::{parse_error, ClipSink, Parsed, SplitRule};
use crate::dataset::ViewKey;
use crate::error::{DataError, Result};
use skelfuse_core::{CoordSpace, LayoutId, LayoutKind, LengthUnit, Part, Sequence};
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

/// How an array's axes map to frames, joints and coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axes {
    /// `[T, J, C]` (or `[T, J*C]`, joint-major).
    Tjc,
    /// `[C*J, T]`: all joints' x, then all y, then all z.
    CjT,
    /// `[J*C, T]`: joint 0's x, y, z, then joint 1's.
    JcT,
}

impl FromStr for Axes {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.replace(' ', "").as_str() {
            "t,j,c" => Ok(Axes::Tjc),
            "cj,t" => Ok(Axes::CjT),
            "jc,t" => Ok(Axes::JcT),
            _ => Err(format!("unknown array axes {s:?}; use t,j,c, cj,t or jc,t")),
        }
    }
}

impl fmt::Display for Axes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Axes::Tjc => "t,j,c",
            Axes::CjT => "cj,t",
            Axes::JcT => "jc,t",
        })
    }
}

/// What the coordinates are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Unit {
    /// 3D, millimetres.
    Mm,
    /// 3D, metres.
    M,
    /// 2D image pixels of an image of this size.
    Px { width: u32, height: u32 },
    /// 2D, normalized to [0, 1] by the image size.
    Normalized,
}

impl Unit {
    /// The coordinate space of the view; `world` picks world over camera coordinates in 3D.
    pub fn space(self, world: bool) -> CoordSpace {
        let len = |unit| if world { CoordSpace::World { unit } } else { CoordSpace::Camera { unit } };
        match self {
            Unit::Mm => len(LengthUnit::Mm),
            Unit::M => len(LengthUnit::M),
            Unit::Px { width, height } => CoordSpace::ImagePixels { width, height },
            Unit::Normalized => CoordSpace::ImageNormalized,
        }
    }
}

#[derive(Debug, Clone)]
pub struct ArraysOptions {
    pub layout: LayoutId,
    pub axes: Axes,
    pub unit: Unit,
    /// 3D coordinates are world (not camera) coordinates.
    pub world: bool,
    /// Where the labels and persons come from.
    pub labelling: Labelling,
    pub fps: f32,
}

/// A numeric array read from a file: its shape and values in storage order.
#[derive(Debug, Clone, PartialEq)]
pub struct Array {
    pub shape: Vec<usize>,
    pub fortran: bool,
    pub values: Vec<f64>,
}

impl Array {
    /// The value at a 2D or 3D index.
    fn at(&self, idx: &[usize]) -> f64 {
        let mut off = 0;
        if self.fortran {
            for k in (0..idx.len()).rev() {
                off = off * self.shape[k] + idx[k];
            }
        } else {
            for (i, n) in idx.iter().zip(&self.shape) {
                off = off * n + i;
            }
        }
        self.values[off]
    }
}

/// Reads a `.npy` array of any float or integer dtype.
pub fn parse_npy(path: &Path, bytes: &[u8]) -> Result<Array> {
    use npyz::{DType, TypeChar};
    let npy = npyz::NpyFile::new(bytes).map_err(|e| parse_error(path, "header", format!("not a .npy file: {e}")))?;
    let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
    let fortran = npy.order() == npyz::Order::Fortran;
    let DType::Plain(ts) = npy.dtype() else {
        return Err(parse_error(path, "dtype", "a structured dtype; expected a plain float or integer array"));
    };
    let size = ts.size_field();
    let n = shape.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
    match n.and_then(|n| n.checked_mul(size as usize)) {
        Some(b) if b <= bytes.len() => {}
        _ => return Err(parse_error(path, "data", format!("shape {shape:?} of {size}-byte values does not fit in {} bytes (truncated?)", bytes.len()))),
    }
    macro_rules! read {
        ($t:ty) => {
            npy.into_vec::<$t>().map(|v| v.into_iter().map(|x| x as f64).collect::<Vec<f64>>())
        };
    }
    let values = match (ts.type_char(), size) {
        (TypeChar::Float, 4) => read!(f32),
        (TypeChar::Float, 8) => read!(f64),
        (TypeChar::Int, 1) => read!(i8),
        (TypeChar::Int, 2) => read!(i16),
        (TypeChar::Int, 4) => read!(i32),
        (TypeChar::Int, 8) => read!(i64),
        (TypeChar::Uint, 1) => read!(u8),
        (TypeChar::Uint, 2) => read!(u16),
        (TypeChar::Uint, 4) => read!(u32),
        (TypeChar::Uint, 8) => read!(u64),
        _ => return Err(parse_error(path, "dtype", format!("{ts}; expected float32/64 or an integer type"))),
    }
    .map_err(|e| parse_error(path, "data", format!("truncated or unreadable: {e}")))?;
    if values.len() != n.unwrap_or(0) {
        return Err(parse_error(path, "data", format!("{} values for shape {shape:?}", values.len())));
    }
    Ok(Array { shape, fortran, values })
}

/// Reads a table of numbers (one row per line; commas, semicolons or blanks between values; a
/// first row that is not all numbers is a header).
pub fn parse_table(path: &Path, text: &str) -> Result<Array> {
    let mut values = Vec::new();
    let (mut rows, mut cols) = (0usize, None::<usize>);
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(|c: char| c == ',' || c == ';' || c.is_whitespace()).filter(|f| !f.is_empty()).collect();
        let parsed: std::result::Result<Vec<f64>, _> = fields.iter().map(|f| f.parse::<f64>()).collect();
        let row = match parsed {
            Ok(r) => r,
            Err(_) if rows == 0 && cols.is_none() && values.is_empty() => {
                cols = Some(fields.len());
                continue;
            }
            Err(e) => return Err(parse_error(path, format!("line {}", n + 1), format!("not a number ({e}): {line:?}"))),
        };
        match cols {
            Some(c) if c != row.len() => {
                return Err(parse_error(path, format!("line {}", n + 1), format!("{} values, the rows before have {c}", row.len())));
            }
            _ => cols = Some(row.len()),
        }
        values.extend(row);
        rows += 1;
    }
    if rows == 0 {
        return Err(parse_error(path, "file", "no rows of numbers"));
    }
    Ok(Array { shape: vec![rows, cols.unwrap_or(0)], fortran: false, values })
}

/// A recording's values as `[T, J, C]` (row-major) with its T and C, checked against the
/// layout's joint count.
pub fn frames_of(path: &Path, a: &Array, axes: Axes, joints: usize, layout: LayoutId) -> Result<(usize, usize, Vec<f64>)> {
    let s = &a.shape;
    let bad = |msg: String| parse_error(path, "shape", format!("{s:?} with array axes {axes}: {msg}"));
    let (t, c) = match (axes, s.len()) {
        (Axes::Tjc, 3) => {
            if s[1] != joints {
                return Err(bad(format!("{} joints, layout {layout} has {joints}", s[1])));
            }
            (s[0], s[2])
        }
        (Axes::Tjc, 2) => {
            if !s[1].is_multiple_of(joints) {
                return Err(bad(format!("{} columns is not a multiple of layout {layout}'s {joints} joints", s[1])));
            }
            (s[0], s[1] / joints)
        }
        (Axes::CjT | Axes::JcT, 2) => {
            if !s[0].is_multiple_of(joints) {
                return Err(bad(format!("{} rows is not a multiple of layout {layout}'s {joints} joints", s[0])));
            }
            (s[1], s[0] / joints)
        }
        (Axes::Tjc, _) => return Err(bad("expected 3 axes [T, J, C] or 2 [T, J*C]".into())),
        _ => return Err(bad("expected 2 axes".into())),
    };
    if t == 0 {
        return Err(parse_error(path, "shape", format!("{s:?}: no frames")));
    }
    let mut out = Vec::with_capacity(t * joints * c);
    for ti in 0..t {
        for j in 0..joints {
            for ci in 0..c {
                out.push(match (axes, s.len()) {
                    (Axes::Tjc, 3) => a.at(&[ti, j, ci]),
                    (Axes::Tjc, _) => a.at(&[ti, j * c + ci]),
                    (Axes::CjT, _) => a.at(&[ci * joints + j, ti]),
                    (Axes::JcT, _) => a.at(&[j * c + ci, ti]),
                });
            }
        }
    }
    Ok((t, c, out))
}

/// Builds the view's sequence from `[T, J, C]` values: C is the space's dimensions, or one more
/// for confidence.
pub fn sequence_of(path: &Path, layout: LayoutId, space: CoordSpace, t: usize, c: usize, values: &[f64]) -> Result<Sequence> {
    let dims = space.dims();
    if c != dims && c != dims + 1 {
        return Err(parse_error(
            path,
            "shape",
            format!("{c} values per joint; the unit gives {dims}D coordinates, so expected {dims} (or {} with a confidence)", dims + 1),
        ));
    }
    let l = layout.layout();
    let j_n = l.num_joints();
    let mut coords = Vec::with_capacity(t * j_n * dims);
    let mut conf = Vec::with_capacity(t * j_n);
    for ti in 0..t {
        for j in 0..j_n {
            let v = &values[(ti * j_n + j) * c..(ti * j_n + j + 1) * c];
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err(parse_error(path, format!("frame {ti}, joint {} ({})", j, l.name(j)), format!("value {x} is not finite")));
            }
            let present = v[..dims].iter().any(|&x| x != 0.0);
            let k = if c > dims { v[dims].clamp(0.0, 1.0) as f32 } else { 1.0 };
            coords.extend(v[..dims].iter().map(|&x| x as f32));
            conf.push(if present { k } else { 0.0 });
        }
    }
    Sequence::new(layout, space, t, coords, conf).map_err(|e| parse_error(path, "data", e))
}

/// Reads one recording file (`.npy` or a table) into the layout's view.
pub fn read_recording(path: &Path, opts: &ArraysOptions) -> Result<Sequence> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    let array = if path.extension().is_some_and(|x| x == "npy") { parse_npy(path, &bytes)? } else { parse_table(path, &String::from_utf8_lossy(&bytes))? };
    let (t, c, values) = frames_of(path, &array, opts.axes, opts.layout.num_joints(), opts.layout)?;
    sequence_of(path, opts.layout, opts.unit.space(opts.world), t, c, &values)
}

fn describe_unit(unit: Unit, world: bool) -> String {
    let frame = if world { "world" } else { "camera" };
    match unit {
        Unit::Mm => format!("{frame} mm"),
        Unit::M => format!("{frame} m"),
        Unit::Px { width, height } => format!("pixels of {width}x{height}"),
        Unit::Normalized => "normalized image coordinates".into(),
    }
}

/// Imports every `<recording>.npy` / `.csv` under `input`, streaming each clip to `sink`.
pub fn import_into(input: &Path, opts: &ArraysOptions, sink: &mut dyn ClipSink) -> Result<Parsed> {
    if opts.layout.layout().kind != LayoutKind::Body {
        return Err(DataError::Import(format!("layout {} is a hand layout; the arrays are a body view", opts.layout)));
    }
    let key = ViewKey::new(Part::Body, opts.unit.space(opts.world).dims());
    let mut read = |path: &Path| -> Result<BTreeMap<ViewKey, Sequence>> { Ok(BTreeMap::from([(key, read_recording(path, opts)?)])) };
    let done = import_labelled(input, &opts.labelling, &["npy", "csv"], &mut read, sink)?;
    Ok(Parsed {
        name: input.file_name().and_then(|n| n.to_str()).unwrap_or("arrays").to_string(),
        description: format!("array recordings ({} layout, axes {}, {}), {}", opts.layout, opts.axes, describe_unit(opts.unit, opts.world), done.note),
        fps: opts.fps,
        classes: done.classes,
        clips: Vec::new(),
        split: SplitRule::PersonRandom,
        errors: done.errors,
    })
}

/// [`import_into`], collecting the clips in memory.
pub fn import(input: &Path, opts: &ArraysOptions) -> Result<Parsed> {
    super::collect(&mut |s| import_into(input, opts, s))
}
