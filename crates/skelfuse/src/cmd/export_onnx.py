"""Writes a skelfuse run's model as ONNX: what `skelfuse export --run RUN --format onnx` runs, in
the Python of the torch venv skelfuse was built with (torch, torchvision, timm, onnx).

    python export_onnx.py SPEC.json

SPEC.json (written by skelfuse): {"arch": "resnet18" | "resnet50" | "swinv2_t" | "stgcn" |
"stgcn++" | "aagcn", "weights": the run's best.safetensors, "classes": [names], "channels": C,
"inputs": [{"name", "shape": [C, H, W]}], "padded": [H', W'] (SwinV2: the size the image is
padded to with zeros at the bottom and right, skelfuse's rule), "graph": {"num_node",
"inward", "center", "mode"} (graph models: the run's graph, as MMAction2's layout dict, and
its graph mode),
"out": the .onnx file to write, "metadata": {key: string}}.

The graph is the PyTorch model skelfuse's parity tests compare against (torchvision's ResNet with
a C-channel conv1; timm's swinv2_tiny_window8_256 built for the padded size, with one patch
embedding per image for the multi-image fusions, concatenated along the channels; MMAction2
1.2's STGCN / AAGCN with GCNHead on the run's graph, fed the `[N, C, V, T]` graph encoding as
`[N, 1, T, V, C]`, which needs mmaction2 as scripts/torch-env.sh installs it), loaded with
the run's weights and traced by torch.onnx's TorchScript exporter at opset 17: inputs named as
the fusion's images with a dynamic batch axis, outputs `logits` and `probabilities` (softmax),
`metadata` as the model's metadata_props. skelfuse then runs the file on ONNX Runtime against
its libtorch model before keeping it.
"""
import json
import sys
import types
import warnings

import torch
import torch.nn.functional as F
from safetensors.torch import load_file


def strict_load(module, sd, allow_missing=lambda k: False):
    missing, unexpected = module.load_state_dict(sd, strict=False)
    missing = [k for k in missing if not (k.endswith("num_batches_tracked") or allow_missing(k))]
    if missing or unexpected:
        raise SystemExit(f"the run's weights do not fit the model: missing {missing[:5]}, unexpected {unexpected[:5]}")


class ResNet(torch.nn.Module):
    def __init__(self, arch, sd, classes, channels):
        super().__init__()
        import torchvision

        m = getattr(torchvision.models, arch)(num_classes=classes)
        m.conv1 = torch.nn.Conv2d(channels, 64, 7, 2, 3, bias=False)
        strict_load(m, sd)
        self.m = m

    def forward(self, image):
        logits = self.m(image)
        return logits, logits.softmax(-1)


class Swin(torch.nn.Module):
    """timm's SwinV2-T for the padded size; several images: one patch embedding each
    (`patch_embed.proj.{i}`), their outputs concatenated along the channels."""

    def __init__(self, sd, classes, channels, images, padded):
        super().__init__()
        import timm

        m = timm.create_model("swinv2_tiny_window8_256", pretrained=False, num_classes=classes, in_chans=channels, img_size=tuple(padded))
        self.images, self.padded = images, tuple(padded)
        sd = dict(sd)
        if images > 1:
            convs = []
            for i in range(images):
                w, b = sd.pop(f"patch_embed.proj.{i}.weight"), sd.pop(f"patch_embed.proj.{i}.bias")
                c = torch.nn.Conv2d(channels, w.shape[0], 4, 4)
                c.weight.data.copy_(w)
                c.bias.data.copy_(b)
                convs.append(c)
            self.convs = torch.nn.ModuleList(convs)
        # timm's relative-position buffers are made from the window sizes, not stored.
        strict_load(m, sd, allow_missing=lambda k: "relative_" in k or (images > 1 and k.startswith("patch_embed.proj.")))
        self.m = m

    def pad(self, x):
        return F.pad(x, (0, self.padded[1] - x.shape[3], 0, self.padded[0] - x.shape[2]))

    def forward(self, *xs):
        if self.images == 1:
            logits = self.m(self.pad(xs[0]))
        else:
            emb = torch.cat([c(self.pad(x)) for c, x in zip(self.convs, xs)], 1)
            h = self.m.patch_embed.norm(emb.permute(0, 2, 3, 1))
            h = self.m.norm(self.m.layers(h))
            logits = self.m.forward_head(h)
        return logits, logits.softmax(-1)


class _Stub(types.ModuleType):
    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return 0


def import_mmaction():
    """MMAction2's graph models. Its 1.2.0 wheel lacks mmaction.models.localizers.drn and
    mmcv-lite imports cv2 for image functions the models never call: both stubbed first."""
    sys.modules.setdefault("cv2", _Stub("cv2"))
    drn = types.ModuleType("mmaction.models.localizers.drn")
    drn.__path__ = []
    sys.modules["mmaction.models.localizers.drn"] = drn
    inner = types.ModuleType("mmaction.models.localizers.drn.drn")
    inner.DRN = type("DRN", (), {})
    sys.modules["mmaction.models.localizers.drn.drn"] = inner
    try:
        from mmaction.models.backbones.aagcn import AAGCN
        from mmaction.models.backbones.stgcn import STGCN
        from mmaction.models.heads.gcn_head import GCNHead
    except ImportError as e:
        raise SystemExit(f"exporting a graph model needs mmaction2==1.2.0 in this Python (scripts/torch-env.sh installs it): {e}")
    return STGCN, AAGCN, GCNHead


def mmaction_backbone(arch, graph_cfg, channels, persons=1):
    """MMAction2's backbone of skelfuse's `arch` (stgcn, stgcn++, aagcn) on `graph_cfg`; also
    what skelfuse's MMAction2 reference scripts build (tests/fixtures, bench/reference.py)."""
    STGCN, AAGCN, _ = import_mmaction()
    if arch == "stgcn":
        return STGCN(graph_cfg=graph_cfg, in_channels=channels)
    if arch == "stgcn++":
        return STGCN(graph_cfg=graph_cfg, in_channels=channels, gcn_adaptive="init", gcn_with_res=True, tcn_type="mstcn")
    if arch == "aagcn":
        return AAGCN(graph_cfg=graph_cfg, in_channels=channels, num_person=persons)
    raise SystemExit(f"no MMAction2 graph model {arch!r}")


class Gcn(torch.nn.Module):
    """MMAction2's backbone and GCNHead on the run's graph; input the graph encoding."""

    def __init__(self, arch, sd, classes, channels, graph):
        super().__init__()
        graph_cfg = dict(layout=dict(num_node=graph["num_node"], inward=[tuple(e) for e in graph["inward"]], center=graph["center"]), mode=graph["mode"])
        self.backbone = mmaction_backbone(arch, graph_cfg, channels)
        self.cls_head = import_mmaction()[2](num_classes=classes, in_channels=256)
        strict_load(self, sd)

    def forward(self, skeleton):
        logits = self.cls_head(self.backbone(skeleton.permute(0, 3, 2, 1).unsqueeze(1)))
        return logits, logits.softmax(-1)


def main():
    spec = json.load(open(sys.argv[1]))
    torch.manual_seed(0)
    sd = load_file(spec["weights"])
    classes, channels, inputs = len(spec["classes"]), spec["channels"], spec["inputs"]
    if spec["arch"] in ("resnet18", "resnet50"):
        model = ResNet(spec["arch"], sd, classes, channels)
    elif spec["arch"] == "swinv2_t":
        model = Swin(sd, classes, channels, len(inputs), spec["padded"])
    elif spec["arch"] in ("stgcn", "stgcn++", "aagcn"):
        model = Gcn(spec["arch"], sd, classes, channels, spec["graph"])
    else:
        raise SystemExit(f"no ONNX export for {spec['arch']}")
    model.eval()
    example = tuple(torch.rand(2, *i["shape"]) for i in inputs)
    names = [i["name"] for i in inputs]
    axes = {n: {0: "batch"} for n in names + ["logits", "probabilities"]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model, example, spec["out"], input_names=names, output_names=["logits", "probabilities"],
                          dynamic_axes=axes, opset_version=17, dynamo=False)
    import onnx

    proto = onnx.load(spec["out"])
    for k, v in spec["metadata"].items():
        p = proto.metadata_props.add()
        p.key, p.value = k, v
    proto.producer_name = "skelfuse"
    onnx.checker.check_model(proto)
    onnx.save(proto, spec["out"])
    print(json.dumps({"torch": torch.__version__, "onnx": onnx.__version__, "opset": 17}))


if __name__ == "__main__":
    main()
