//! `skelfuse layouts`: the built-in joint layouts, and any layout as a layout TOML file.

use crate::cli::layout_arg;
use anyhow::Result;
use clap::Args;
use skelfuse_core::{LayoutId, LayoutKind};

#[derive(Debug, Args)]
pub struct LayoutsArgs {
    /// Print this layout (a built-in name, or a layout TOML file to check) as a layout TOML file.
    #[arg(long, value_parser = layout_arg)]
    pub show: Option<skelfuse_core::LayoutId>,
}

pub fn run(a: LayoutsArgs) -> Result<()> {
    if let Some(id) = a.show {
        print!("{}", id.def().to_toml());
        return Ok(());
    }
    println!("{:20} {:5} {:>6}  wrists", "layout", "kind", "joints");
    for id in LayoutId::ALL {
        let l = id.layout();
        let kind = match l.kind {
            LayoutKind::Body => "body",
            LayoutKind::Hand => "hand",
        };
        let wrists = match (l.wrists, l.hand_wrist) {
            (Some((a, b)), _) => format!("{}, {}", l.name(a), l.name(b)),
            (None, Some(w)) => l.name(w).to_string(),
            (None, None) => "-".into(),
        };
        println!("{:20} {:5} {:>6}  {wrists}", id.as_str(), kind, l.num_joints());
    }
    println!("\n`skelfuse layouts --show NAME > my.toml` writes one as a layout file to edit;");
    println!("`--layout my.toml` uses it (import arrays, import bvh, import pyskl).");
    Ok(())
}
