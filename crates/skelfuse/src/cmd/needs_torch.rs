//! The commands that need libtorch, in a build without it (the deploy build): each takes any
//! arguments and refuses with what to do instead.

use anyhow::{bail, Result};
use clap::Args;
use std::ffi::OsString;

/// Whatever was passed to a command this build leaves out.
#[derive(Debug, Args)]
pub struct NeedsTorch {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    args: Vec<OsString>,
}

impl NeedsTorch {
    fn refuse(&self, command: &str) -> Result<()> {
        bail!(
            "`skelfuse {command}` needs libtorch, which this build (the deploy build, --no-default-features --features deploy) leaves out: \
             run it with the default build on the training machine; this build runs exported runs (skelfuse export --format onnx): \
             recognize, stream, predict, eval, segment, and pose, holistic, hands"
        )
    }
}

pub mod train {
    pub type TrainArgs = super::NeedsTorch;
    pub fn run(a: TrainArgs) -> anyhow::Result<std::process::ExitCode> {
        a.refuse("train").map(|()| std::process::ExitCode::FAILURE)
    }
}

pub mod sweep {
    pub type SweepArgs = super::NeedsTorch;
    pub fn run(a: SweepArgs) -> anyhow::Result<()> {
        a.refuse("sweep")
    }
}

pub mod demo {
    pub type DemoArgs = super::NeedsTorch;
    pub fn run(a: DemoArgs) -> anyhow::Result<()> {
        a.refuse("demo")
    }
}

pub mod forward {
    pub type ForwardArgs = super::NeedsTorch;
    pub fn run(a: ForwardArgs) -> anyhow::Result<()> {
        a.refuse("forward")
    }
}

pub mod refine {
    pub type RefineArgs = super::NeedsTorch;
    pub fn run(a: RefineArgs) -> anyhow::Result<()> {
        a.refuse("refine")
    }
}

pub mod bench {
    pub type BenchStepArgs = super::NeedsTorch;
    pub type BenchPipelineArgs = super::NeedsTorch;
    pub type BenchStreamArgs = super::NeedsTorch;
    pub fn step(a: BenchStepArgs) -> anyhow::Result<()> {
        a.refuse("bench-step")
    }
    pub fn pipeline(a: BenchPipelineArgs) -> anyhow::Result<()> {
        a.refuse("bench-pipeline")
    }
    pub fn stream(a: BenchStreamArgs) -> anyhow::Result<()> {
        a.refuse("bench-stream")
    }
}
