//! Starting weights by name, as timm and torchvision name them.
//!
//! A weights setting (`[model] weights`, `train --weights`, `forward --weights`) is one of:
//! - `hf-hub:ORG/NAME` or `hf-hub:ORG/NAME@REVISION` (timm's spelling): `model.safetensors`
//!   (else `pytorch_model.bin`) of that Hugging Face Hub model repository, with its
//!   `config.json`, whose `architecture` must be one that the run's model is
//!   ([`timm_architectures`]). Downloaded by the `hf-hub` crate into the Hub's standard cache
//!   (`$HF_HOME/hub`, else `~/.cache/huggingface/hub`; shared with Python's `huggingface_hub`),
//!   from `$HF_ENDPOINT` (default `https://huggingface.co`); a file already in the cache is
//!   used without asking the Hub. `HF_HUB_OFFLINE=1` reads the cache only. A downloaded file whose
//!   sha256 is not the one the Hub announced (its ETag, for files stored in Git LFS) is removed
//!   and refused.
//! - `http://...` / `https://...` (torchvision's URLs) or `torchvision:ARCH.WEIGHTS` (for
//!   example `torchvision:resnet50.IMAGENET1K_V1`, [`TORCHVISION`]): downloaded into
//!   torchvision's cache (`$TORCH_HOME/hub/checkpoints`, else `~/.cache/torch/hub/checkpoints`)
//!   unless there already; as torchvision does, the sha256 of a download must begin with the
//!   hex digits after the first `-` of the file name that runs up to a `.`
//!   (`resnet50-0676ba61.pth`), else it is refused and not kept.
//! - anything else: a local file (safetensors, `torch.save` `.pth`, libtorch archive).
//!
//! Without network access, the error names the file to fetch elsewhere and where to put it.

use crate::error::{NnError, Result};
use crate::models::settings::Arch;
use hf_hub::api::sync::ApiBuilder;
use hf_hub::{Cache, Repo, RepoType};
use sha2::{Digest, Sha256};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// torchvision's weights that skelfuse's models take, by `ARCH.WEIGHTS` (torchvision's enum
/// member names) and their download URLs (torchvision 0.28's `ResNet*_Weights`).
pub const TORCHVISION: &[(&str, &str)] = &[
    ("resnet18.IMAGENET1K_V1", "https://download.pytorch.org/models/resnet18-f37072fd.pth"),
    ("resnet50.IMAGENET1K_V1", "https://download.pytorch.org/models/resnet50-0676ba61.pth"),
    ("resnet50.IMAGENET1K_V2", "https://download.pytorch.org/models/resnet50-11ad3fa6.pth"),
];

/// Where a weights setting points.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    File(PathBuf),
    Hub { repo: String, revision: Option<String> },
    Url(String),
}

impl Source {
    /// Reads a weights setting (see the module docs).
    pub fn parse(spec: &str) -> Result<Self> {
        if let Some(id) = spec.strip_prefix("hf-hub:") {
            let (repo, revision) = match id.split_once('@') {
                Some((r, rev)) => (r, Some(rev.to_string())),
                None => (id, None),
            };
            let valid = |s: &str| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
            if !matches!(repo.split_once('/'), Some((org, name)) if valid(org) && valid(name)) || revision.as_deref().is_some_and(str::is_empty) {
                return Err(NnError::Config(format!("weights {spec:?}: a Hub name is hf-hub:ORG/NAME or hf-hub:ORG/NAME@REVISION")));
            }
            return Ok(Source::Hub { repo: repo.to_string(), revision });
        }
        if let Some(name) = spec.strip_prefix("torchvision:") {
            return TORCHVISION.iter().find(|(n, _)| *n == name).map(|(_, u)| Source::Url(u.to_string())).ok_or_else(|| {
                let known: Vec<&str> = TORCHVISION.iter().map(|(n, _)| *n).collect();
                NnError::Config(format!("weights {spec:?}: torchvision names known: {}", known.join(", ")))
            });
        }
        if spec.starts_with("http://") || spec.starts_with("https://") {
            return Ok(Source::Url(spec.to_string()));
        }
        Ok(Source::File(PathBuf::from(spec)))
    }
}

/// timm's names for the architecture of each skelfuse model (a Hub repository's
/// `config.json` `architecture`).
pub fn timm_architectures(arch: Arch) -> &'static [&'static str] {
    match arch {
        Arch::Resnet18 => &["resnet18"],
        Arch::Resnet50 => &["resnet50"],
        Arch::Swinv2T => &["swinv2_tiny_window8_256"],
        Arch::Stgcn | Arch::StgcnPlusPlus | Arch::Aagcn => &[],
    }
}

/// The local file of a weights setting for a model of `arch`, downloaded first where it names
/// a Hub repository or a URL not yet in its cache (a progress bar on stderr).
pub fn resolve(spec: &str, arch: Arch) -> Result<PathBuf> {
    match Source::parse(spec)? {
        Source::File(p) => Ok(p),
        Source::Hub { repo, revision } => hub(&repo, revision.as_deref(), arch),
        Source::Url(url) => from_url(&url),
    }
}

fn offline() -> bool {
    std::env::var("HF_HUB_OFFLINE").is_ok_and(|v| matches!(v.to_ascii_lowercase().as_str(), "1" | "true" | "yes" | "on"))
}

fn endpoint() -> String {
    std::env::var("HF_ENDPOINT").ok().filter(|e| !e.is_empty()).unwrap_or_else(|| "https://huggingface.co".into()).trim_end_matches('/').to_string()
}

fn hub(repo: &str, revision: Option<&str>, arch: Arch) -> Result<PathBuf> {
    let name = match revision {
        Some(r) => format!("hf-hub:{repo}@{r}"),
        None => format!("hf-hub:{repo}"),
    };
    let rev = revision.unwrap_or("main").to_string();
    let cache = Cache::from_env();
    let cached = cache.repo(Repo::with_revision(repo.to_string(), RepoType::Model, rev.clone()));
    let repo_dir = cache.path().join(format!("models--{}", repo.replace('/', "--")));
    let place = |file: &str| {
        format!(
            "fetch {}/{repo}/resolve/{rev}/{file} where there is network and set weights to that file's path, or put it into the Hub cache as {}/snapshots/COMMIT/{file} with {}/refs/{rev} holding COMMIT (any name) and set HF_HUB_OFFLINE=1",
            endpoint(),
            repo_dir.display(),
            repo_dir.display()
        )
    };
    let api = || {
        ApiBuilder::from_env()
            .with_progress(false)
            .build()
            .map_err(|e| NnError::Config(format!("{name}: cannot set up the Hub client: {e}")))
            .map(|a| a.repo(Repo::with_revision(repo.to_string(), RepoType::Model, rev.clone())))
    };
    // The file of `candidates` in the cache, else the first one the Hub has (None where it has
    // none of them: 404).
    let fetch = |candidates: &[&str]| -> Result<Option<PathBuf>> {
        if let Some(p) = candidates.iter().find_map(|f| cached.get(f)) {
            return Ok(Some(p));
        }
        if offline() {
            return Err(NnError::Download(format!("{name}: HF_HUB_OFFLINE is set and {} is not in the cache; {}", candidates[0], place(candidates[0]))));
        }
        let api = api()?;
        for file in candidates {
            eprintln!("weights {name}: downloading {file} into {}", repo_dir.display());
            match api.download_with_progress(file, Bar::default()) {
                Ok(p) => {
                    verify_blob(&p, &name, file)?;
                    return Ok(Some(p));
                }
                Err(hf_hub::api::sync::ApiError::RequestError(e)) if matches!(*e, ureq::Error::Status(404, _)) => continue,
                Err(e) => {
                    let why = match &e {
                        hf_hub::api::sync::ApiError::RequestError(r) if matches!(**r, ureq::Error::Status(401 | 403, _)) => {
                            format!("{e} (a gated or private repository needs a token: HF_TOKEN or {})", cache.token_path().display())
                        }
                        _ => e.to_string(),
                    };
                    return Err(NnError::Download(format!(
                        "{name}: cannot download {file} from {} ({why}); without network access: {}",
                        endpoint(),
                        place(file)
                    )));
                }
            }
        }
        Ok(None)
    };
    // config.json names the architecture; without it (none in the repository, or not
    // fetched: the weights' own fetch then says why) the tensor names are the only check.
    match fetch(&["config.json"]) {
        Ok(Some(config)) => check_architecture(&config, &name, arch)?,
        Ok(None) => eprintln!("weights {name}: no config.json; the architecture is checked by the tensor names only"),
        Err(_) => eprintln!("weights {name}: config.json not fetched; the architecture is checked by the tensor names only"),
    }
    fetch(&["model.safetensors", "pytorch_model.bin"])?
        .ok_or_else(|| NnError::Download(format!("{name}: the repository has neither model.safetensors nor pytorch_model.bin")))
}

fn check_architecture(config: &Path, name: &str, arch: Arch) -> Result<()> {
    let text = std::fs::read_to_string(config).map_err(|e| NnError::Io { path: config.to_path_buf(), source: e })?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| NnError::File { path: config.to_path_buf(), msg: format!("{name}'s config.json: {e}") })?;
    let Some(found) = v.get("architecture").and_then(|a| a.as_str()) else {
        eprintln!("weights {name}: config.json names no architecture; the architecture is checked by the tensor names only");
        return Ok(());
    };
    let want = timm_architectures(arch);
    if want.is_empty() {
        return Err(NnError::Config(format!("{name} holds a timm {found}; {} is a graph model, whose weights are an MMAction2 state dict", arch.name())));
    }
    if !want.contains(&found) {
        return Err(NnError::Config(format!("{name} holds a timm {found}; the model is {} (timm's {})", arch.name(), want.join(" or "))));
    }
    Ok(())
}

/// Checks a downloaded Hub file against its blob name (the ETag: sha256 for Git LFS files);
/// a mismatch removes the download.
fn verify_blob(pointer: &Path, name: &str, file: &str) -> Result<()> {
    let Ok(blob) = std::fs::canonicalize(pointer) else { return Ok(()) };
    let etag = blob.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    if etag.len() != 64 || !etag.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Ok(());
    }
    let digest = sha256_file(&blob)?;
    if !digest.eq_ignore_ascii_case(&etag) {
        let _ = std::fs::remove_file(pointer);
        let _ = std::fs::remove_file(&blob);
        return Err(NnError::File {
            path: pointer.to_path_buf(),
            msg: format!("{name}: the downloaded {file} has sha256 {digest}, the Hub announced {etag}: the download is corrupt and was removed; run again"),
        });
    }
    Ok(())
}

fn sha256_file(path: &Path) -> Result<String> {
    let mut f = std::fs::File::open(path).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).map_err(|e| NnError::Io { path: path.to_path_buf(), source: e })?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex(&h.finalize()))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// torchvision's cache of downloaded checkpoints.
pub fn torch_checkpoints() -> PathBuf {
    let home = std::env::var_os("TORCH_HOME").map(PathBuf::from).unwrap_or_else(|| {
        let cache =
            std::env::var_os("XDG_CACHE_HOME").map(PathBuf::from).unwrap_or_else(|| PathBuf::from(std::env::var_os("HOME").unwrap_or_default()).join(".cache"));
        cache.join("torch")
    });
    home.join("hub").join("checkpoints")
}

/// The hash prefix torchvision checks: the hex digits after the first `-` of `file` that are
/// followed by a `.` (its `-([a-f0-9]*)\.`), if any.
pub fn hash_prefix(file: &str) -> Option<&str> {
    file.match_indices('-').find_map(|(i, _)| {
        let rest = &file[i + 1..];
        let n = rest.bytes().take_while(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(b)).count();
        rest[n..].starts_with('.').then(|| &rest[..n])
    })
}

fn from_url(url: &str) -> Result<PathBuf> {
    let file = url.rsplit('/').next().unwrap_or_default().split(['?', '#']).next().unwrap_or_default().to_string();
    if file.is_empty() {
        return Err(NnError::Config(format!("weights {url}: the URL names no file")));
    }
    let dir = torch_checkpoints();
    let dest = dir.join(&file);
    if dest.is_file() {
        return Ok(dest);
    }
    let place = format!("without network access, fetch {url} elsewhere and put it at {} (or set weights to its path)", dest.display());
    std::fs::create_dir_all(&dir).map_err(|e| NnError::Io { path: dir.clone(), source: e })?;
    eprintln!("weights {url}: downloading into {}", dir.display());
    // The proxy settings of the environment, as torch.hub's urllib takes them; a stalled
    // connection ends the download after a minute.
    let agent = ureq::AgentBuilder::new().try_proxy_from_env(true).timeout_read(std::time::Duration::from_secs(60)).build();
    let response = agent.get(url).call().map_err(|e| NnError::Download(format!("cannot download {url} ({e}); {place}")))?;
    let size: Option<u64> = response.header("Content-Length").and_then(|s| s.parse().ok());
    let partial = dir.join(format!(".{file}.partial"));
    let mut out = std::fs::File::create(&partial).map_err(|e| NnError::Io { path: partial.clone(), source: e })?;
    let mut bar = Bar::default();
    hf_hub::api::Progress::init(&mut bar, size.unwrap_or(0) as usize, &file);
    let mut h = Sha256::new();
    let mut reader = response.into_reader();
    let mut buf = vec![0u8; 1 << 20];
    let fail = |partial: &Path, msg: String| {
        let _ = std::fs::remove_file(partial);
        NnError::Download(msg)
    };
    loop {
        let n = reader.read(&mut buf).map_err(|e| fail(&partial, format!("downloading {url}: {e}; {place}")))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
        out.write_all(&buf[..n]).map_err(|e| NnError::Io { path: partial.clone(), source: e })?;
        hf_hub::api::Progress::update(&mut bar, n);
    }
    hf_hub::api::Progress::finish(&mut bar);
    out.sync_all().map_err(|e| NnError::Io { path: partial.clone(), source: e })?;
    drop(out);
    let digest = hex(&h.finalize());
    if let Some(prefix) = hash_prefix(&file) {
        if !digest.starts_with(prefix) {
            let _ = std::fs::remove_file(&partial);
            return Err(NnError::File {
                path: dest,
                msg: format!("the download of {url} has sha256 {digest}, which does not begin with {prefix} as its name says: refused, not kept"),
            });
        }
    }
    std::fs::rename(&partial, &dest).map_err(|e| NnError::Io { path: dest.clone(), source: e })?;
    Ok(dest)
}

/// A download progress bar on stderr (hidden where stderr is not a terminal).
#[derive(Default)]
struct Bar(Option<indicatif::ProgressBar>);

impl hf_hub::api::Progress for Bar {
    fn init(&mut self, size: usize, filename: &str) {
        if self.0.is_none() {
            let bar = indicatif::ProgressBar::new(size as u64);
            bar.set_style(
                indicatif::ProgressStyle::with_template("{msg} [{bar:30}] {bytes}/{total_bytes} {bytes_per_sec} {eta}")
                    .expect("valid template")
                    .progress_chars("=> "),
            );
            bar.set_message(filename.to_string());
            self.0 = Some(bar);
        }
    }
    fn update(&mut self, size: usize) {
        if let Some(b) = &self.0 {
            b.inc(size as u64);
        }
    }
    fn finish(&mut self) {
        if let Some(b) = &self.0 {
            b.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_read_as_timm_and_torchvision_spell_them() {
        assert_eq!(Source::parse("hf-hub:timm/resnet50.tv_in1k").unwrap(), Source::Hub { repo: "timm/resnet50.tv_in1k".into(), revision: None });
        assert_eq!(
            Source::parse("hf-hub:timm/swinv2_tiny_window8_256.ms_in1k@a1b2").unwrap(),
            Source::Hub { repo: "timm/swinv2_tiny_window8_256.ms_in1k".into(), revision: Some("a1b2".into()) }
        );
        assert_eq!(
            Source::parse("torchvision:resnet50.IMAGENET1K_V1").unwrap(),
            Source::Url("https://download.pytorch.org/models/resnet50-0676ba61.pth".into())
        );
        assert_eq!(Source::parse("weights/r50.safetensors").unwrap(), Source::File("weights/r50.safetensors".into()));
        for bad in ["hf-hub:resnet50", "hf-hub:timm/", "hf-hub:timm/x@", "hf-hub:a/b/c", "torchvision:resnet50.V9"] {
            let e = Source::parse(bad).unwrap_err().to_string();
            assert!(e.contains(bad), "{bad}: {e}");
        }
    }

    #[test]
    fn hash_prefixes_follow_torchvision() {
        assert_eq!(hash_prefix("resnet50-0676ba61.pth"), Some("0676ba61"));
        assert_eq!(hash_prefix("swin_v2_t-b137f0e2.pth"), Some("b137f0e2"));
        assert_eq!(hash_prefix("my-model.pth"), None);
        assert_eq!(hash_prefix("model.pth"), None);
        assert_eq!(hash_prefix("a-b-c0ffee.pt"), Some("c0ffee"));
    }
}
