//! Weights by name (`hf-hub:ORG/NAME`, torchvision URLs and names): checkpoints made at test
//! time by tests/fixtures/make_hub_reference.py (timm's save_for_hf, torchvision + torch.save)
//! are served from a loopback HTTP server in the Hugging Face Hub's URL layout and in
//! torchvision's; `skelfuse forward` downloads each by name into empty caches, reads them again
//! without the server, and its logits equal PyTorch's within 1e-4. Corrupt downloads, wrong
//! hash prefixes, a wrong architecture and a machine without network are refused with the file
//! named.

mod common;

use common::scratch;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use tch::Tensor;

const COMMIT: &str = "0123456789abcdef0123456789abcdef01234567";

fn sha256(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Serves `root` as the Hub (`/ORG/NAME/resolve/REV/FILE` from `root/hub/ORG/NAME/FILE`, with
/// the commit, ETag and byte-range headers the Hub sends) and as download.pytorch.org
/// (`/models/FILE`). The repository `timm/corrupt.bad` announces the sha256 of resnet50's
/// safetensors and serves other bytes. Stops when the flag is set.
fn serve(root: PathBuf, stop: Arc<AtomicBool>) -> (String, std::thread::JoinHandle<()>) {
    let server = tiny_http::Server::http("127.0.0.1:0").unwrap();
    let url = format!("http://{}", server.server_addr().to_ip().unwrap());
    let handle = std::thread::spawn(move || {
        while !stop.load(Ordering::SeqCst) {
            let Ok(Some(req)) = server.recv_timeout(std::time::Duration::from_millis(50)) else { continue };
            let path = req.url().split('?').next().unwrap_or_default().to_string();
            let parts: Vec<&str> = path.trim_start_matches('/').split('/').collect();
            let (file, announce, hub) = match parts.as_slice() {
                ["timm", "corrupt.bad", "resolve", _, f] => {
                    let good = root.join("hub/timm/resnet50.tv_in1k").join(f);
                    let mut bytes = std::fs::read(&good).unwrap_or_default();
                    let announce = sha256(&bytes);
                    if *f == "model.safetensors" {
                        let n = bytes.len();
                        bytes[n - 100] ^= 0xff;
                    }
                    (Some(bytes), Some(announce), true)
                }
                [org, name, "resolve", _, f] => (std::fs::read(root.join("hub").join(org).join(name).join(f)).ok(), None, true),
                ["models", f] => (std::fs::read(root.join("models").join(f)).ok(), None, false),
                _ => (None, None, false),
            };
            let Some(bytes) = file else {
                let _ = req.respond(tiny_http::Response::from_string("not found").with_status_code(404));
                continue;
            };
            let size = bytes.len();
            let (start, end) = match req.headers().iter().find(|h| h.field.equiv("Range")).map(|h| h.value.as_str().to_string()) {
                Some(r) => {
                    let spec = r.trim_start_matches("bytes=");
                    let (a, b) = spec.split_once('-').unwrap();
                    let a: usize = a.parse().unwrap();
                    let b: usize = if b.is_empty() { size - 1 } else { b.parse::<usize>().unwrap().min(size - 1) };
                    (a, b)
                }
                None => (0, size - 1),
            };
            let body = bytes[start..=end].to_vec();
            let mut resp = tiny_http::Response::from_data(body).with_status_code(if start > 0 || end + 1 < size { 206 } else { 200 });
            let header = |k: &str, v: &str| tiny_http::Header::from_bytes(k.as_bytes(), v.as_bytes()).unwrap();
            resp.add_header(header("Content-Range", &format!("bytes {start}-{end}/{size}")));
            if hub {
                let etag = announce.unwrap_or_else(|| sha256(&bytes));
                resp.add_header(header("X-Repo-Commit", COMMIT));
                resp.add_header(header("ETag", &format!("\"{etag}\"")));
                resp.add_header(header("X-Linked-Etag", &format!("\"{etag}\"")));
            }
            let _ = req.respond(resp);
        }
    });
    (url, handle)
}

struct Env {
    hf_home: PathBuf,
    torch_home: PathBuf,
    endpoint: String,
    offline: bool,
}

fn forward(env: &Env, arch: &str, weights: &str, input: &Path, output: &Path) -> Output {
    let mut cmd = common::bin();
    cmd.args(["forward", "--arch", arch, "--weights", weights, "--input"]).arg(input).arg("--output").arg(output);
    cmd.env("HF_HOME", &env.hf_home).env("TORCH_HOME", &env.torch_home).env("HF_ENDPOINT", &env.endpoint).env_remove("HF_HUB_OFFLINE");
    if env.offline {
        cmd.env("HF_HUB_OFFLINE", "1");
    }
    cmd.output().unwrap()
}

/// `forward` on the case's input gives PyTorch's logits within 1e-4.
fn check(env: &Env, dir: &Path, io: &BTreeMap<String, Tensor>, case: &str, arch: &str, weights: &str) {
    let input = dir.join(format!("{case}.input.safetensors"));
    if !input.exists() {
        Tensor::write_safetensors(&[("input", &io[&format!("{case}.input")])], &input).unwrap();
    }
    let output = dir.join(format!("{case}.out.safetensors"));
    let _ = std::fs::remove_file(&output);
    let out = forward(env, arch, weights, &input, &output);
    assert!(out.status.success(), "{case} ({weights}) failed: {}", String::from_utf8_lossy(&out.stderr));
    let got: BTreeMap<String, Tensor> = Tensor::read_safetensors(&output).unwrap().into_iter().collect();
    let want = &io[&format!("{case}.logits")];
    let diff = (&got["logits"] - want).abs().max().double_value(&[]);
    eprintln!("{case} from {weights}: max abs diff {diff:e}");
    assert!(diff <= 1e-4, "{case} from {weights}: max abs diff {diff}");
}

fn refused(env: &Env, arch: &str, weights: &str, input: &Path, dir: &Path) -> String {
    let out = forward(env, arch, weights, input, &dir.join("refused.safetensors"));
    assert!(!out.status.success(), "{weights} should be refused");
    assert!(!dir.join("refused.safetensors").exists());
    String::from_utf8(out.stderr).unwrap()
}

#[test]
fn weights_by_name_are_downloaded_cached_checked_and_equal_pytorch() {
    let dir = scratch("weights_by_name");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/make_hub_reference.py");
    let Some(refs) = skelfuse_core::testing::run_reference_script(&script, &dir.join("served")) else { return };
    let io: BTreeMap<String, Tensor> = Tensor::read_safetensors(refs.join("io.safetensors")).unwrap().into_iter().collect();
    let tv: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(refs.join("torchvision_urls.json")).unwrap()).unwrap();
    let tv_file = tv["tv_resnet50"].as_str().unwrap().to_string();

    let stop = Arc::new(AtomicBool::new(false));
    let (url, server) = serve(refs.clone(), stop.clone());
    let env = Env { hf_home: dir.join("hf"), torch_home: dir.join("torch"), endpoint: url.clone(), offline: false };
    let cases = [
        ("timm_resnet50", "resnet50", "hf-hub:timm/resnet50.tv_in1k".to_string()),
        ("timm_swinv2", "swinv2_t", "hf-hub:timm/swinv2_tiny_window8_256.ms_in1k".to_string()),
        // A revision pin, and a repository with only pytorch_model.bin (torch.save).
        ("timm_resnet18", "resnet18", format!("hf-hub:timm/resnet18.a1_in1k@{COMMIT}")),
        ("tv_resnet50", "resnet50", format!("{url}/models/{tv_file}")),
    ];
    for (case, arch, weights) in &cases {
        check(&env, &dir, &io, case, arch, weights);
    }
    // Into the standard cache layouts.
    let snapshot = env.hf_home.join("hub/models--timm--resnet50.tv_in1k/snapshots").join(COMMIT).join("model.safetensors");
    assert!(snapshot.exists(), "{}", snapshot.display());
    assert_eq!(std::fs::read_to_string(env.hf_home.join("hub/models--timm--resnet50.tv_in1k/refs/main")).unwrap(), COMMIT);
    assert!(env.torch_home.join("hub/checkpoints").join(&tv_file).exists());

    // A download whose bytes are not what the Hub announced, and a torchvision file whose name
    // carries another hash: refused naming the file, nothing kept.
    let input = dir.join("timm_resnet50.input.safetensors");
    let err = refused(&env, "resnet50", "hf-hub:timm/corrupt.bad", &input, &dir);
    assert!(err.contains("model.safetensors") && err.contains("sha256") && err.contains("corrupt"), "{err}");
    let corrupt = env.hf_home.join("hub/models--timm--corrupt.bad");
    let announced = sha256(&std::fs::read(refs.join("hub/timm/resnet50.tv_in1k/model.safetensors")).unwrap());
    assert!(!corrupt.join("blobs").join(&announced).exists() && !corrupt.join("snapshots").join(COMMIT).join("model.safetensors").exists());
    let err = refused(&env, "resnet50", &format!("{url}/models/resnet50-deadbeef.pth"), &input, &dir);
    assert!(err.contains("resnet50-deadbeef.pth") && err.contains("deadbeef") && err.contains("sha256"), "{err}");
    assert!(!env.torch_home.join("hub/checkpoints/resnet50-deadbeef.pth").exists());
    // A repository of another architecture.
    let err = refused(&env, "resnet18", "hf-hub:timm/resnet50.tv_in1k", &input, &dir);
    assert!(err.contains("timm resnet50") && err.contains("resnet18"), "{err}");

    // Without the server: the caches answer.
    stop.store(true, Ordering::SeqCst);
    server.join().unwrap();
    for (case, arch, weights) in &cases {
        check(&env, &dir, &io, case, arch, weights);
    }
    // Each torchvision:NAME is torchvision's own URL for it: read from its cache under that
    // URL's file name (a resnet18 and a resnet50 checkpoint placed there).
    for (name, want) in tv["urls"].as_object().unwrap() {
        let file = want.as_str().unwrap().rsplit('/').next().unwrap();
        let (case, arch, src) = if name.starts_with("resnet18") {
            ("timm_resnet18", "resnet18", refs.join("hub/timm/resnet18.a1_in1k/pytorch_model.bin"))
        } else {
            ("tv_resnet50", "resnet50", refs.join("models").join(&tv_file))
        };
        std::fs::copy(src, env.torch_home.join("hub/checkpoints").join(file)).unwrap();
        check(&env, &dir, &io, case, arch, &format!("torchvision:{name}"));
    }

    // `train --weights NAME` starts from the cached repository (offline), and the run records
    // the name.
    let data = dir.join("data");
    common::ok(&["synth", "--out", data.to_str().unwrap(), "--persons", "6", "--clips-per-class", "2", "--seed", "3"]);
    let cfg = dir.join("tiny.toml");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/synthetic-small.toml")).unwrap();
    std::fs::write(&cfg, text.replace("size = 64", "size = 32").replace("batch_size = 16", "batch_size = 8").replace("device = \"auto\"", "device = \"cpu\""))
        .unwrap();
    let pinned = format!("hf-hub:timm/resnet18.a1_in1k@{COMMIT}");
    let run_dir = dir.join("run");
    let mut train = common::bin();
    train.args(["train", "--config", cfg.to_str().unwrap(), "--data", data.to_str().unwrap(), "--out", run_dir.to_str().unwrap()]);
    train.args(["--weights", &pinned, "--max-steps", "1", "--quiet"]).env("HF_HOME", &env.hf_home).env("HF_HUB_OFFLINE", "1");
    let out = train.output().unwrap();
    assert!(out.status.success(), "train --weights {pinned}: {}", String::from_utf8_lossy(&out.stderr));
    let recorded = std::fs::read_to_string(run_dir.join("config.toml")).unwrap();
    assert!(recorded.contains(&format!("weights = \"{pinned}\"")), "{recorded}");
    let mut bad = common::bin();
    let out = bad.args(["train", "--config", cfg.to_str().unwrap(), "--weights", "hf-hub:resnet18", "--out"]).arg(dir.join("run-bad")).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("hf-hub:ORG/NAME") && !dir.join("run-bad").exists(), "{err}");

    // Empty caches and no network: the error says which file to put where.
    let fresh = Env { hf_home: dir.join("hf-empty"), torch_home: dir.join("torch-empty"), endpoint: url.clone(), offline: false };
    let err = refused(&fresh, "resnet50", "hf-hub:timm/resnet50.tv_in1k", &input, &dir);
    let repo = fresh.hf_home.join("hub/models--timm--resnet50.tv_in1k");
    assert!(err.contains("without network access") && err.contains(&format!("{}/snapshots/COMMIT/", repo.display())), "{err}");
    assert!(err.contains(&format!("{url}/timm/resnet50.tv_in1k/resolve/main/")), "{err}");
    let err = refused(&fresh, "resnet50", &format!("{url}/models/{tv_file}"), &input, &dir);
    assert!(err.contains(&fresh.torch_home.join("hub/checkpoints").join(&tv_file).display().to_string()), "{err}");
    let offline = Env { offline: true, ..fresh };
    let err = refused(&offline, "resnet50", "hf-hub:timm/resnet50.tv_in1k", &input, &dir);
    assert!(err.contains("HF_HUB_OFFLINE") && err.contains("model.safetensors") && err.contains(&repo.display().to_string()), "{err}");
    // About a gigabyte of checkpoints and caches.
    std::fs::remove_dir_all(&dir).unwrap();
}
