//! Layouts defined at run time: a [`LayoutDef`] (what a layout TOML file or a dataset's
//! manifest holds) is checked and registered in this process's registry, which hands out a
//! `Copy` [`LayoutId::Custom`] that works wherever a built-in layout does.
//!
//! Registration is idempotent: defining the same layout twice returns the same id; a different
//! definition under a name already in use is refused, so one name means one joint order in a
//! process. Registered layouts live as long as the process (a handful per run).

use super::{Layout, LayoutId, LayoutKind};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;
use std::sync::RwLock;

/// Most joints a layout may have (a bound for untrusted files).
pub const MAX_JOINTS: usize = 4096;

/// A layout as data: the form of a layout TOML file, and how a dataset stores a custom layout.
///
/// ```toml
/// name = "azure_upper_23"
/// kind = "body"                                   # or "hand"; default "body"
/// joints = ["pelvis", "spine_navel", ...]         # array order
/// parents = ["", "pelvis", ...]                   # "" for the one root
/// wrists = { left = "wrist_left", right = "wrist_right" }   # body layouts, optional
/// # wrist = "wrist"                               # hand layouts: default the root
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayoutDef {
    pub name: String,
    #[serde(default = "body")]
    pub kind: LayoutKind,
    pub joints: Vec<String>,
    pub parents: Vec<String>,
    /// Body layouts: the wrist joints (the hand pipeline's crops, the 3D hand placement).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wrists: Option<Wrists>,
    /// Hand layouts: the joint at the wrist (default: the root).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wrist: Option<String>,
}

fn body() -> LayoutKind {
    LayoutKind::Body
}

/// A body layout's wrist joints, by name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wrists {
    pub left: String,
    pub right: String,
}

struct Entry {
    def: LayoutDef,
    layout: &'static Layout,
}

static REGISTRY: RwLock<Vec<Entry>> = RwLock::new(Vec::new());

pub(super) fn get(i: u16) -> &'static Layout {
    let reg = REGISTRY.read().unwrap_or_else(|e| e.into_inner());
    reg[i as usize].layout
}

pub(super) fn def_of(i: u16) -> LayoutDef {
    let reg = REGISTRY.read().unwrap_or_else(|e| e.into_inner());
    reg[i as usize].def.clone()
}

pub(super) fn find(name: &str) -> Option<LayoutId> {
    let reg = REGISTRY.read().unwrap_or_else(|e| e.into_inner());
    reg.iter().position(|e| e.def.name == name).map(|i| LayoutId::Custom(i as u16))
}

/// The names of the registered layouts, in registration order.
pub fn registered() -> Vec<String> {
    let reg = REGISTRY.read().unwrap_or_else(|e| e.into_inner());
    reg.iter().map(|e| e.def.name.clone()).collect()
}

impl LayoutDef {
    /// Checks the definition; an error names the key and entry at fault.
    pub fn check(&self) -> Result<(), String> {
        self.resolve().map(|_| ())
    }

    /// Parent index per joint, the wrists, the hand wrist.
    #[allow(clippy::type_complexity)]
    fn resolve(&self) -> Result<(Vec<Option<usize>>, Option<(usize, usize)>, Option<usize>), String> {
        let n = &self.name;
        if n.is_empty() || n.len() > 64 || !n.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c)) {
            return Err(format!("name {n:?}: use 1 to 64 letters, digits, '_', '-' or '.'"));
        }
        if self.joints.is_empty() {
            return Err("joints: the list is empty".into());
        }
        if self.joints.len() > MAX_JOINTS {
            return Err(format!("joints: {} joints, at most {MAX_JOINTS}", self.joints.len()));
        }
        let mut index: HashMap<&str, usize> = HashMap::new();
        for (i, j) in self.joints.iter().enumerate() {
            if j.is_empty() {
                return Err(format!("joints[{i}]: empty name"));
            }
            if let Some(first) = index.insert(j.as_str(), i) {
                return Err(format!("joints[{i}]: {j:?} occurs twice (also joints[{first}])"));
            }
        }
        if self.parents.len() != self.joints.len() {
            return Err(format!("parents: {} entries for {} joints (one per joint, \"\" for the root)", self.parents.len(), self.joints.len()));
        }
        let mut parents = Vec::with_capacity(self.joints.len());
        let mut root: Option<usize> = None;
        for (i, p) in self.parents.iter().enumerate() {
            if p.is_empty() {
                if let Some(r) = root {
                    return Err(format!("parents[{i}]: {:?} has no parent, nor has {:?}; a layout has one root", self.joints[i], self.joints[r]));
                }
                root = Some(i);
                parents.push(None);
                continue;
            }
            let &pi = index.get(p.as_str()).ok_or_else(|| format!("parents[{i}] (of {:?}): unknown joint {p:?}", self.joints[i]))?;
            if pi == i {
                return Err(format!("parents[{i}]: {p:?} is its own parent"));
            }
            parents.push(Some(pi));
        }
        if root.is_none() {
            return Err("parents: no root; exactly one joint needs the parent \"\"".into());
        }
        // With one root and every parent known, a joint that does not reach the root within J
        // steps is on a cycle.
        for start in 0..parents.len() {
            let mut path = vec![start];
            let mut cur = start;
            while let Some(p) = parents[cur] {
                if let Some(k) = path.iter().position(|&q| q == p) {
                    let cycle: Vec<&str> = path[k..].iter().chain([&p]).map(|&q| self.joints[q].as_str()).collect();
                    return Err(format!("parents: cycle {}", cycle.join(" -> ")));
                }
                path.push(p);
                cur = p;
            }
        }
        let joint = |key: &str, name: &str| -> Result<usize, String> {
            index.get(name).copied().ok_or_else(|| format!("{key}: {name:?} is not a joint of the layout"))
        };
        match self.kind {
            LayoutKind::Body => {
                if self.wrist.is_some() {
                    return Err("wrist: a body layout names `wrists = { left, right }`; `wrist` is for hand layouts".into());
                }
                let wrists = match &self.wrists {
                    Some(w) => {
                        let (l, r) = (joint("wrists.left", &w.left)?, joint("wrists.right", &w.right)?);
                        if l == r {
                            return Err(format!("wrists: left and right are the same joint {:?}", w.left));
                        }
                        Some((l, r))
                    }
                    None => None,
                };
                Ok((parents, wrists, None))
            }
            LayoutKind::Hand => {
                if self.wrists.is_some() {
                    return Err("wrists: a hand layout has one `wrist = \"...\"`, not left and right".into());
                }
                let w = match &self.wrist {
                    Some(w) => joint("wrist", w)?,
                    None => root.expect("checked above"),
                };
                Ok((parents, None, Some(w)))
            }
        }
    }

    /// Reads a layout TOML file; errors name the file and the key or line.
    pub fn from_toml_file(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        Self::from_toml(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Parses and checks a layout TOML document.
    pub fn from_toml(text: &str) -> Result<Self, String> {
        let def: LayoutDef = toml::from_str(text).map_err(|e| e.to_string().trim_end().to_string())?;
        def.check()?;
        Ok(def)
    }

    /// The definition as a layout TOML document.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a layout definition serializes")
    }
}

/// Checks and registers `def`; the same definition again returns the same id.
pub(super) fn define(def: LayoutDef) -> Result<LayoutId, String> {
    if LayoutId::ALL.iter().any(|b| b.as_str() == def.name) {
        return Err(format!("name {:?} is a built-in layout; give the custom layout another name", def.name));
    }
    let (parents, wrists, hand_wrist) = def.resolve()?;
    let mut reg = REGISTRY.write().unwrap_or_else(|e| e.into_inner());
    if let Some(i) = reg.iter().position(|e| e.def.name == def.name) {
        if reg[i].def == def {
            return Ok(LayoutId::Custom(i as u16));
        }
        return Err(format!("a different layout named {:?} is already in use; give this one another name", def.name));
    }
    let i = u16::try_from(reg.len()).map_err(|_| "too many custom layouts in one process".to_string())?;
    let leak = |s: &str| -> &'static str { Box::leak(s.to_string().into_boxed_str()) };
    let joints: Vec<(&'static str, Option<usize>)> = def.joints.iter().zip(parents).map(|(j, p)| (leak(j), p)).collect();
    let layout: &'static Layout = Box::leak(Box::new(Layout {
        id: LayoutId::Custom(i),
        name: leak(&def.name),
        kind: def.kind,
        joints: Box::leak(joints.into_boxed_slice()),
        wrists,
        hand_wrist,
    }));
    reg.push(Entry { def, layout });
    Ok(LayoutId::Custom(i))
}
