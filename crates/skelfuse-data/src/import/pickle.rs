//! A small pure-Rust reader and writer of Python pickles, for the PYSKL / MMAction2
//! annotation files: dicts, lists, tuples, strings, numbers and NumPy arrays.
//!
//! General pickle crates turn unknown classes into opaque values, which loses NumPy arrays
//! (their dtype is a constructor argument that the generic handling drops). This reader runs
//! the pickle machine for protocols 2 to 5 and knows the few callables that NumPy and Python
//! 3 use for these files:
//! `numpy.core.multiarray._reconstruct` / `numpy._core.multiarray._reconstruct` with its
//! `BUILD` state, `numpy.dtype`, `numpy.core.numeric._frombuffer` / `numpy._core.numeric._frombuffer`
//! (protocol 5), `_codecs.encode` (bytes under protocol 2) and `builtins.bytearray`. Any other
//! callable is an error naming it. Memoized containers are shared, as in Python.
//!
//! It also reads the pickle inside a `torch.save` archive (`data.pkl`): storages arrive as
//! persistent ids `('storage', torch.<Type>Storage, key, location, numel)` ([`Value::Storage`],
//! whose bytes are the archive's `data/<key>` entry), tensors as
//! `torch._utils._rebuild_tensor_v2(storage, offset, size, stride, ...)` ([`Value::Tensor`]),
//! parameters as `torch._utils._rebuild_parameter(tensor, ...)`, state dicts as
//! `collections.OrderedDict` (their `_metadata` state is dropped).
//!
//! The writer emits protocol 4 with arrays as `numpy.core.multiarray._reconstruct`, which
//! NumPy 1.x and 2.x both load.

use std::cell::RefCell;
use std::rc::Rc;

/// A NumPy array: dtype string (`<f4`, `<f8`, `<i8`, ...), shape, C-order raw bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    pub dtype: String,
    pub shape: Vec<usize>,
    pub data: Vec<u8>,
}

impl NdArray {
    /// A float32 array.
    pub fn from_f32(shape: Vec<usize>, values: &[f32]) -> Self {
        Self { dtype: "<f4".into(), shape, data: values.iter().flat_map(|v| v.to_le_bytes()).collect() }
    }

    /// The values as f32 (from float32, float64 or integer arrays, little-endian).
    pub fn to_f32(&self) -> Result<Vec<f32>, PickleError> {
        self.values_f32().map_err(PickleError)
    }

    fn values_f32(&self) -> Result<Vec<f32>, String> {
        let n: usize = self.shape.iter().product();
        let kind = self.dtype.trim_start_matches(['<', '|', '=']);
        let size = match kind {
            "f4" | "i4" | "u4" => 4,
            "f8" | "i8" | "u8" => 8,
            "f2" | "i2" | "u2" => 2,
            "i1" | "u1" | "b1" => 1,
            other => return Err(format!("dtype {other} is not supported")),
        };
        if self.dtype.starts_with('>') {
            return Err(format!("big-endian dtype {} is not supported", self.dtype));
        }
        if self.data.len() != n * size {
            return Err(format!("{} bytes for shape {:?} of {}", self.data.len(), self.shape, self.dtype));
        }
        let c = self.data.chunks_exact(size);
        Ok(match kind {
            "f4" => c.map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect(),
            "f8" => c.map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")) as f32).collect(),
            "i4" => c.map(|b| i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32).collect(),
            "u4" => c.map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32).collect(),
            "i8" => c.map(|b| i64::from_le_bytes(b.try_into().expect("8 bytes")) as f32).collect(),
            "u8" => c.map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")) as f32).collect(),
            "f2" => return Err("float16 arrays are not supported".into()),
            "i2" => c.map(|b| i16::from_le_bytes([b[0], b[1]]) as f32).collect(),
            "u2" => c.map(|b| u16::from_le_bytes([b[0], b[1]]) as f32).collect(),
            "i1" => c.map(|b| b[0] as i8 as f32).collect(),
            _ => c.map(|b| b[0] as f32).collect(),
        })
    }
}

/// A Python value.
#[derive(Debug, Clone)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    List(Rc<RefCell<Vec<Value>>>),
    Tuple(Vec<Value>),
    Dict(Rc<RefCell<Vec<(Value, Value)>>>),
    Array(NdArray),
    Dtype(String),
    /// A global (module, name) before it is called.
    Global(String, String),
    /// `_reconstruct(...)` awaiting its `BUILD` state.
    PendingArray,
    /// A torch storage: the archive entry `data/<key>`, its element type as a NumPy dtype
    /// string (`<f4`, `<f2`, `bf16`, `<i8`, `|b1`, ...) and its element count.
    Storage {
        key: String,
        dtype: String,
        numel: usize,
    },
    /// A torch tensor: a strided view (in elements) of a storage.
    Tensor(TorchTensor),
}

/// A tensor of a `torch.save` pickle: `size` / `stride` elements from `offset` of the storage.
#[derive(Debug, Clone, PartialEq)]
pub struct TorchTensor {
    pub storage: String,
    pub dtype: String,
    pub storage_numel: usize,
    pub offset: usize,
    pub size: Vec<usize>,
    pub stride: Vec<usize>,
}

/// The element type of `torch.<name>` storages, as a NumPy-style dtype string.
fn storage_dtype(name: &str) -> Option<&'static str> {
    Some(match name {
        "FloatStorage" => "<f4",
        "DoubleStorage" => "<f8",
        "HalfStorage" => "<f2",
        "BFloat16Storage" => "bf16",
        "LongStorage" => "<i8",
        "IntStorage" => "<i4",
        "ShortStorage" => "<i2",
        "CharStorage" => "|i1",
        "ByteStorage" => "|u1",
        "BoolStorage" => "|b1",
        _ => return None,
    })
}

impl Value {
    pub fn list(v: Vec<Value>) -> Self {
        Value::List(Rc::new(RefCell::new(v)))
    }
    pub fn dict(v: Vec<(Value, Value)>) -> Self {
        Value::Dict(Rc::new(RefCell::new(v)))
    }
    pub fn str(s: &str) -> Self {
        Value::Str(s.to_string())
    }

    /// Looks up a string key of a dict.
    pub fn get(&self, key: &str) -> Option<Value> {
        match self {
            Value::Dict(d) => d.borrow().iter().find(|(k, _)| matches!(k, Value::Str(s) if s == key)).map(|(_, v)| v.clone()),
            _ => None,
        }
    }

    /// Items of a list or tuple.
    pub fn items(&self) -> Option<Vec<Value>> {
        match self {
            Value::List(l) => Some(l.borrow().clone()),
            Value::Tuple(t) => Some(t.clone()),
            _ => None,
        }
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }

    pub fn as_int(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            Value::Bool(b) => Some(*b as i64),
            Value::Array(a) if a.shape.iter().product::<usize>() == 1 => a.to_f32().ok().map(|v| v[0] as i64),
            _ => None,
        }
    }

    pub fn kind(&self) -> &'static str {
        match self {
            Value::None => "None",
            Value::Bool(_) => "bool",
            Value::Int(_) => "int",
            Value::Float(_) => "float",
            Value::Str(_) => "str",
            Value::Bytes(_) => "bytes",
            Value::List(_) => "list",
            Value::Tuple(_) => "tuple",
            Value::Dict(_) => "dict",
            Value::Array(_) => "ndarray",
            Value::Dtype(_) => "dtype",
            Value::Global(..) => "global",
            Value::PendingArray => "ndarray (unbuilt)",
            Value::Storage { .. } => "torch storage",
            Value::Tensor(_) => "torch tensor",
        }
    }
}

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if self.b.len() - self.pos < n {
            return Err(format!("truncated at byte {} (wanted {n} more bytes)", self.pos));
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<usize, String> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]) as usize)
    }
    fn u32(&mut self) -> Result<usize, String> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
    }
    fn u64(&mut self) -> Result<usize, String> {
        let b = self.take(8)?;
        usize::try_from(u64::from_le_bytes(b.try_into().expect("8 bytes"))).map_err(|_| "length overflows".to_string())
    }
    fn line(&mut self) -> Result<String, String> {
        let rest = &self.b[self.pos..];
        let n = rest.iter().position(|&c| c == b'\n').ok_or_else(|| format!("truncated at byte {}: unterminated line", self.pos))?;
        let s = String::from_utf8_lossy(&rest[..n]).into_owned();
        self.pos += n + 1;
        Ok(s)
    }
    fn utf8(&mut self, n: usize) -> Result<String, String> {
        let at = self.pos;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| format!("byte {at}: invalid UTF-8 string"))
    }
}

/// Why a pickle could not be read: what went wrong and at which byte (or in which array).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct PickleError(pub String);

/// Parses a pickle. Errors say what went wrong and at which byte.
pub fn load(bytes: &[u8]) -> Result<Value, PickleError> {
    load_ops(bytes).map_err(PickleError)
}

fn load_ops(bytes: &[u8]) -> Result<Value, String> {
    let mut r = Reader { b: bytes, pos: 0 };
    let mut stack: Vec<Value> = Vec::new();
    let mut marks: Vec<usize> = Vec::new();
    let mut memo: std::collections::HashMap<usize, Value> = std::collections::HashMap::new();
    macro_rules! pop {
        () => {
            stack.pop().ok_or_else(|| format!("byte {}: stack underflow", r.pos))?
        };
    }
    let pop_mark = |stack: &mut Vec<Value>, marks: &mut Vec<usize>, pos: usize| -> Result<Vec<Value>, String> {
        let m = marks.pop().ok_or_else(|| format!("byte {pos}: no MARK"))?;
        if m > stack.len() {
            return Err(format!("byte {pos}: MARK beyond the stack"));
        }
        Ok(stack.split_off(m))
    };
    loop {
        let at = r.pos;
        let op = r.u8()?;
        match op {
            0x80 => {
                let v = r.u8()?;
                if v > 5 {
                    return Err(format!("pickle protocol {v} is not supported"));
                }
            }
            0x95 => {
                r.take(8)?;
            } // FRAME
            b'.' => return stack.pop().ok_or_else(|| "empty pickle".to_string()),
            b'(' => marks.push(stack.len()),
            b'}' => stack.push(Value::dict(Vec::new())),
            b']' => stack.push(Value::list(Vec::new())),
            b')' => stack.push(Value::Tuple(Vec::new())),
            b'N' => stack.push(Value::None),
            0x88 => stack.push(Value::Bool(true)),
            0x89 => stack.push(Value::Bool(false)),
            b'J' => {
                let b = r.take(4)?;
                stack.push(Value::Int(i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as i64));
            }
            b'K' => {
                let v = r.u8()?;
                stack.push(Value::Int(v as i64));
            }
            b'M' => {
                let v = r.u16()?;
                stack.push(Value::Int(v as i64));
            }
            0x8a => {
                let n = r.u8()? as usize;
                let b = r.take(n)?;
                if n > 8 {
                    return Err(format!("byte {at}: integer of {n} bytes is too large"));
                }
                let mut buf = [if b.last().is_some_and(|&x| x & 0x80 != 0) { 0xff } else { 0 }; 8];
                buf[..n].copy_from_slice(b);
                stack.push(Value::Int(i64::from_le_bytes(buf)));
            }
            b'G' => {
                let b = r.take(8)?;
                stack.push(Value::Float(f64::from_be_bytes(b.try_into().expect("8 bytes"))));
            }
            0x8c => {
                let n = r.u8()? as usize;
                stack.push(Value::Str(r.utf8(n)?));
            }
            b'X' => {
                let n = r.u32()?;
                stack.push(Value::Str(r.utf8(n)?));
            }
            0x8d => {
                let n = r.u64()?;
                stack.push(Value::Str(r.utf8(n)?));
            }
            b'C' => {
                let n = r.u8()? as usize;
                stack.push(Value::Bytes(r.take(n)?.to_vec()));
            }
            b'B' => {
                let n = r.u32()?;
                stack.push(Value::Bytes(r.take(n)?.to_vec()));
            }
            0x8e | 0x96 => {
                let n = r.u64()?;
                stack.push(Value::Bytes(r.take(n)?.to_vec()));
            }
            b'U' => {
                let n = r.u8()? as usize;
                stack.push(Value::Str(r.take(n)?.iter().map(|&c| c as char).collect()));
            }
            b'T' => {
                let n = r.u32()?;
                stack.push(Value::Str(r.take(n)?.iter().map(|&c| c as char).collect()));
            }
            b'q' => {
                let i = r.u8()? as usize;
                memo.insert(i, stack.last().cloned().ok_or_else(|| format!("byte {at}: BINPUT on empty stack"))?);
            }
            b'r' => {
                let i = r.u32()?;
                memo.insert(i, stack.last().cloned().ok_or_else(|| format!("byte {at}: LONG_BINPUT on empty stack"))?);
            }
            0x94 => {
                let i = memo.len();
                memo.insert(i, stack.last().cloned().ok_or_else(|| format!("byte {at}: MEMOIZE on empty stack"))?);
            }
            b'h' => {
                let i = r.u8()? as usize;
                stack.push(memo.get(&i).cloned().ok_or_else(|| format!("byte {at}: memo {i} unset"))?);
            }
            b'j' => {
                let i = r.u32()?;
                stack.push(memo.get(&i).cloned().ok_or_else(|| format!("byte {at}: memo {i} unset"))?);
            }
            b'a' => {
                let v = pop!();
                match stack.last() {
                    Some(Value::List(l)) => l.borrow_mut().push(v),
                    _ => return Err(format!("byte {at}: APPEND to a non-list")),
                }
            }
            b'e' => {
                let items = pop_mark(&mut stack, &mut marks, at)?;
                match stack.last() {
                    Some(Value::List(l)) => l.borrow_mut().extend(items),
                    _ => return Err(format!("byte {at}: APPENDS to a non-list")),
                }
            }
            b's' => {
                let v = pop!();
                let k = pop!();
                match stack.last() {
                    Some(Value::Dict(d)) => d.borrow_mut().push((k, v)),
                    _ => return Err(format!("byte {at}: SETITEM on a non-dict")),
                }
            }
            b'u' => {
                let items = pop_mark(&mut stack, &mut marks, at)?;
                if items.len() % 2 != 0 {
                    return Err(format!("byte {at}: SETITEMS with an odd item count"));
                }
                match stack.last() {
                    Some(Value::Dict(d)) => {
                        let mut d = d.borrow_mut();
                        let mut it = items.into_iter();
                        while let (Some(k), Some(v)) = (it.next(), it.next()) {
                            d.push((k, v));
                        }
                    }
                    _ => return Err(format!("byte {at}: SETITEMS on a non-dict")),
                }
            }
            b't' => {
                let items = pop_mark(&mut stack, &mut marks, at)?;
                stack.push(Value::Tuple(items));
            }
            0x85 => {
                let a = pop!();
                stack.push(Value::Tuple(vec![a]));
            }
            0x86 => {
                let b = pop!();
                let a = pop!();
                stack.push(Value::Tuple(vec![a, b]));
            }
            0x87 => {
                let c = pop!();
                let b = pop!();
                let a = pop!();
                stack.push(Value::Tuple(vec![a, b, c]));
            }
            b'l' => {
                let items = pop_mark(&mut stack, &mut marks, at)?;
                stack.push(Value::list(items));
            }
            b'd' => {
                let items = pop_mark(&mut stack, &mut marks, at)?;
                let mut it = items.into_iter();
                let mut d = Vec::new();
                while let (Some(k), Some(v)) = (it.next(), it.next()) {
                    d.push((k, v));
                }
                stack.push(Value::dict(d));
            }
            b'c' => {
                let module = r.line()?;
                let name = r.line()?;
                stack.push(Value::Global(module, name));
            }
            0x93 => {
                let name = pop!();
                let module = pop!();
                match (module, name) {
                    (Value::Str(m), Value::Str(n)) => stack.push(Value::Global(m, n)),
                    _ => return Err(format!("byte {at}: STACK_GLOBAL needs two strings")),
                }
            }
            b'R' | 0x81 => {
                let args = pop!();
                let f = pop!();
                let args = match args {
                    Value::Tuple(t) => t,
                    other => return Err(format!("byte {at}: call arguments are a {}", other.kind())),
                };
                stack.push(call(f, args, at)?);
            }
            b'b' => {
                let state = pop!();
                let obj = pop!();
                stack.push(build(obj, state, at)?);
            }
            b'Q' => {
                let pid = pop!();
                stack.push(persistent(pid, at)?);
            }
            other => return Err(format!("byte {at}: pickle opcode 0x{other:02x} is not supported")),
        }
    }
}

/// A persistent id: only torch's storages are known.
fn persistent(pid: Value, at: usize) -> Result<Value, String> {
    let Value::Tuple(t) = &pid else {
        return Err(format!("byte {at}: persistent id is a {}", pid.kind()));
    };
    match t.as_slice() {
        [Value::Str(tag), Value::Global(module, name), key, _location, numel] if tag == "storage" && module == "torch" => {
            let dtype = storage_dtype(name).ok_or_else(|| format!("byte {at}: torch.{name} is not a supported storage type"))?;
            let key = match key {
                Value::Str(k) => k.clone(),
                Value::Int(i) => i.to_string(),
                other => return Err(format!("byte {at}: storage key is a {}", other.kind())),
            };
            let numel = numel.as_int().and_then(|n| usize::try_from(n).ok()).ok_or_else(|| format!("byte {at}: bad storage size"))?;
            Ok(Value::Storage { key, dtype: dtype.to_string(), numel })
        }
        _ => Err(format!("byte {at}: persistent id {pid:?} is not a torch storage")),
    }
}

fn call(f: Value, args: Vec<Value>, at: usize) -> Result<Value, String> {
    let Value::Global(module, name) = f else {
        return Err(format!("byte {at}: calling a {}", f.kind()));
    };
    let bad = |what: &str| format!("byte {at}: {module}.{name}: {what}");
    match (module.as_str(), name.as_str()) {
        ("numpy.core.multiarray" | "numpy._core.multiarray", "_reconstruct") => Ok(Value::PendingArray),
        ("numpy", "dtype") => match args.first() {
            Some(Value::Str(s)) => Ok(Value::Dtype(normalize_dtype(s))),
            _ => Err(bad("expected a dtype name")),
        },
        ("_codecs", "encode") => match args.first() {
            Some(Value::Str(s)) => Ok(Value::Bytes(s.chars().map(|c| c as u32 as u8).collect())),
            _ => Err(bad("expected a string")),
        },
        ("builtins" | "__builtin__", "bytearray") => match args.first() {
            Some(Value::Bytes(b)) => Ok(Value::Bytes(b.clone())),
            None => Ok(Value::Bytes(Vec::new())),
            _ => Err(bad("expected bytes")),
        },
        ("numpy.core.numeric" | "numpy._core.numeric", "_frombuffer") => match args.as_slice() {
            [Value::Bytes(b), Value::Dtype(d), Value::Tuple(shape), order] => {
                if order.as_str() == Some("F") && shape.len() > 1 {
                    return Err(bad("Fortran-order arrays are not supported"));
                }
                Ok(Value::Array(NdArray { dtype: d.clone(), shape: shape_of(shape).ok_or_else(|| bad("bad shape"))?, data: b.clone() }))
            }
            _ => Err(bad("expected (buffer, dtype, shape, order)")),
        },
        ("collections", "OrderedDict") if args.is_empty() => Ok(Value::dict(Vec::new())),
        ("torch._utils", "_rebuild_tensor_v2") => match args.as_slice() {
            [Value::Storage { key, dtype, numel }, offset, Value::Tuple(size), Value::Tuple(stride), ..] => {
                let offset = offset.as_int().and_then(|o| usize::try_from(o).ok()).ok_or_else(|| bad("bad storage offset"))?;
                let size = shape_of(size).ok_or_else(|| bad("bad size"))?;
                let stride = shape_of(stride).ok_or_else(|| bad("bad stride"))?;
                if size.len() != stride.len() {
                    return Err(bad("size and stride differ in length"));
                }
                // The last element read must lie inside the storage.
                let last = offset + size.iter().zip(&stride).map(|(n, s)| n.saturating_sub(1) * s).sum::<usize>();
                if size.iter().all(|&n| n > 0) && last >= *numel {
                    return Err(bad(&format!("a view up to element {last} of a storage of {numel}")));
                }
                Ok(Value::Tensor(TorchTensor { storage: key.clone(), dtype: dtype.clone(), storage_numel: *numel, offset, size, stride }))
            }
            _ => Err(bad("expected (storage, offset, size, stride, ...)")),
        },
        ("torch._utils", "_rebuild_parameter" | "_rebuild_parameter_with_state") => match args.into_iter().next() {
            Some(t @ Value::Tensor(_)) => Ok(t),
            _ => Err(bad("expected a tensor")),
        },
        _ => Err(format!("byte {at}: {module}.{name} is not supported")),
    }
}

fn build(obj: Value, state: Value, at: usize) -> Result<Value, String> {
    match (obj, state) {
        (Value::PendingArray, Value::Tuple(s)) if s.len() == 5 => {
            let shape = match &s[1] {
                Value::Tuple(t) => shape_of(t).ok_or_else(|| format!("byte {at}: bad array shape"))?,
                _ => return Err(format!("byte {at}: bad array shape")),
            };
            let dtype = match &s[2] {
                Value::Dtype(d) => d.clone(),
                other => return Err(format!("byte {at}: array dtype is a {}", other.kind())),
            };
            if matches!(s[3], Value::Bool(true)) && shape.len() > 1 {
                return Err(format!("byte {at}: Fortran-order arrays are not supported"));
            }
            let data = match &s[4] {
                Value::Bytes(b) => b.clone(),
                Value::Str(t) => t.chars().map(|c| c as u32 as u8).collect(),
                other => return Err(format!("byte {at}: array data is a {}", other.kind())),
            };
            Ok(Value::Array(NdArray { dtype, shape, data }))
        }
        (Value::Dtype(d), Value::Tuple(s)) => {
            // State (version, byte order, ...): apply the byte order.
            match s.get(1).and_then(|v| v.as_str()) {
                Some(o @ ("<" | ">")) => Ok(Value::Dtype(format!("{o}{}", d.trim_start_matches(['<', '>', '|', '='])))),
                _ => Ok(Value::Dtype(d)),
            }
        }
        // An OrderedDict's attributes (a state dict's `_metadata`): not kept.
        (d @ Value::Dict(_), Value::Dict(_)) => Ok(d),
        (obj, _) => Err(format!("byte {at}: cannot BUILD a {}", obj.kind())),
    }
}

fn shape_of(t: &[Value]) -> Option<Vec<usize>> {
    t.iter().map(|v| v.as_int().and_then(|i| usize::try_from(i).ok())).collect()
}

fn normalize_dtype(s: &str) -> String {
    match s.trim_start_matches(['<', '|', '=']) {
        "float32" => "<f4".into(),
        "float64" => "<f8".into(),
        "int64" => "<i8".into(),
        "int32" => "<i4".into(),
        other => format!("<{other}"),
    }
}

/// Serializes a value as a protocol 4 pickle. Torch storages and tensors are read-only values
/// (they live in an archive beside the pickle) and are written as `None`.
pub fn dump(v: &Value) -> Vec<u8> {
    let mut out = vec![0x80, 4];
    write(v, &mut out);
    out.push(b'.');
    out
}

fn write_str(s: &str, out: &mut Vec<u8>) {
    if s.len() < 256 {
        out.push(0x8c);
        out.push(s.len() as u8);
    } else {
        out.push(b'X');
        out.extend((s.len() as u32).to_le_bytes());
    }
    out.extend(s.as_bytes());
}

fn write(v: &Value, out: &mut Vec<u8>) {
    match v {
        Value::None => out.push(b'N'),
        Value::Bool(b) => out.push(if *b { 0x88 } else { 0x89 }),
        Value::Int(i) => {
            if let Ok(x) = i32::try_from(*i) {
                out.push(b'J');
                out.extend(x.to_le_bytes());
            } else {
                out.extend([0x8a, 8]);
                out.extend(i.to_le_bytes());
            }
        }
        Value::Float(f) => {
            out.push(b'G');
            out.extend(f.to_be_bytes());
        }
        Value::Str(s) => write_str(s, out),
        Value::Bytes(b) => {
            out.push(b'B');
            out.extend((b.len() as u32).to_le_bytes());
            out.extend(b);
        }
        Value::List(l) => {
            out.extend([b']', b'(']);
            for x in l.borrow().iter() {
                write(x, out);
            }
            out.push(b'e');
        }
        Value::Tuple(t) => {
            out.push(b'(');
            for x in t {
                write(x, out);
            }
            out.push(b't');
        }
        Value::Dict(d) => {
            out.extend([b'}', b'(']);
            for (k, x) in d.borrow().iter() {
                write(k, out);
                write(x, out);
            }
            out.push(b'u');
        }
        Value::Array(a) => {
            out.extend(b"cnumpy.core.multiarray\n_reconstruct\n");
            out.extend(b"cnumpy\nndarray\n");
            out.extend([b'K', 0, 0x85]);
            out.extend([b'C', 1, b'b', 0x87, b'R']);
            out.push(b'(');
            out.extend([b'K', 1]);
            write(&Value::Tuple(a.shape.iter().map(|&s| Value::Int(s as i64)).collect()), out);
            write(&Value::Dtype(a.dtype.clone()), out);
            out.push(0x89);
            write(&Value::Bytes(a.data.clone()), out);
            out.extend([b't', b'b']);
        }
        Value::Dtype(d) => {
            out.extend(b"cnumpy\ndtype\n");
            write_str(d.trim_start_matches(['<', '>', '|', '=']), out);
            out.extend([0x89, 0x88, 0x87, b'R']);
            let order = if d.starts_with('>') { ">" } else { "<" };
            write(
                &Value::Tuple(vec![Value::Int(3), Value::str(order), Value::None, Value::None, Value::None, Value::Int(-1), Value::Int(-1), Value::Int(0)]),
                out,
            );
            out.push(b'b');
        }
        Value::Global(m, n) => {
            out.push(b'c');
            out.extend(m.as_bytes());
            out.push(b'\n');
            out.extend(n.as_bytes());
            out.push(b'\n');
        }
        Value::PendingArray | Value::Storage { .. } | Value::Tensor(_) => out.push(b'N'),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn own_pickles_round_trip() {
        let a = NdArray::from_f32(vec![1, 2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, -6.5]);
        let v = Value::dict(vec![
            (Value::str("x"), Value::list(vec![Value::Int(1), Value::Int(-70000), Value::Int(1 << 40), Value::Float(0.25)])),
            (Value::str("a"), Value::Array(a.clone())),
            (Value::str("t"), Value::Tuple(vec![Value::str("é"), Value::None, Value::Bool(true)])),
        ]);
        let back = load(&dump(&v)).unwrap();
        let x: Vec<i64> = back.get("x").unwrap().items().unwrap().iter().take(3).map(|v| v.as_int().unwrap()).collect();
        assert_eq!(x, vec![1, -70000, 1 << 40]);
        match back.get("a").unwrap() {
            Value::Array(b) => assert_eq!(b, a),
            other => panic!("{other:?}"),
        }
        assert_eq!(back.get("t").unwrap().items().unwrap()[0].as_str(), Some("é"));
    }

    #[test]
    fn truncation_and_unknown_callables_are_errors() {
        let bytes = dump(&Value::list(vec![Value::str("abc"); 10]));
        for n in 0..bytes.len() {
            assert!(load(&bytes[..n]).is_err(), "prefix {n}");
        }
        let evil = b"\x80\x04cos\nsystem\n\x8c\x02ls\x85R.";
        assert!(load(evil).unwrap_err().to_string().contains("os.system"));
    }
}
