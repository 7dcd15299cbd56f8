"""Trains torchvision's ResNet-18 for one epoch on a skelfuse dataset's skeleton images (values 0-1).

    python train_resnet18.py DATASET_DIR [--fusion stacked-s4] [--size 224] [--epochs 1]
"""

import argparse

import torch
import torchvision

from skelfuse.torch import SkeletonImages

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("data")
p.add_argument("--fusion", default="stacked-s4")
p.add_argument("--size", type=int, default=224)
p.add_argument("--batch", type=int, default=16)
p.add_argument("--epochs", type=int, default=1)
a = p.parse_args()

train = SkeletonImages(a.data, "train", fusion=a.fusion, size=a.size, range="unit")
val = SkeletonImages(a.data, "val", fusion=a.fusion, size=a.size, range="unit")
channels = train[0][0].shape[0]  # 3 for 3D skeletons (x, y, z), 2 for 2D
model = torchvision.models.resnet18(num_classes=len(train.classes))
model.conv1 = torch.nn.Conv2d(channels, 64, kernel_size=7, stride=2, padding=3, bias=False)
opt = torch.optim.Adam(model.parameters(), lr=1e-3)
loader = torch.utils.data.DataLoader(train, batch_size=a.batch, shuffle=True, num_workers=2)
for epoch in range(1, a.epochs + 1):
    model.train()
    for images, labels in loader:
        opt.zero_grad()
        loss = torch.nn.functional.cross_entropy(model(images), labels)
        loss.backward()
        opt.step()
    model.eval()
    with torch.no_grad():
        right = sum((model(x).argmax(1) == y).sum().item() for x, y in torch.utils.data.DataLoader(val, batch_size=64))
    print(f"epoch {epoch}: train loss {loss.item():.3f}, val top-1 {right / len(val):.3f}")
