"""pycocotools on a docksim dataset (tests/coco/coco_eval.sh): masks and COCOeval AP 1.0."""
import json
import os
import sys

import numpy as np
from PIL import Image
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

root = sys.argv[1]
info = json.load(open(os.path.join(root, "dataset_info.json")))
scene_dir = os.path.join(root, info["split"], "000000")
gt = COCO(os.path.join(root, "coco_keypoints.json"))
cat = gt.loadCats(gt.getCatIds())[0]
assert len(cat["kpt_oks_sigmas"]) == len(cat["keypoints"]) == 7
anns = gt.loadAnns(gt.getAnnIds())
assert len(anns) == info["frames"], (len(anns), info["frames"])

# The RLE decodes to mask_visib; the depth is set exactly on mask.
for a in anns:
    k = a["image_id"]
    m = gt.annToMask(a).astype(bool)
    visib = np.array(Image.open(os.path.join(scene_dir, "mask_visib", f"{k:06d}_000000.png"))) > 0
    full = np.array(Image.open(os.path.join(scene_dir, "mask", f"{k:06d}_000000.png"))) > 0
    depth = np.array(Image.open(os.path.join(scene_dir, "depth", f"{k:06d}.png")))
    assert depth.dtype == np.uint16 or depth.dtype == np.int32, depth.dtype
    assert (m == visib).all(), f"frame {k}: annToMask differs from mask_visib"
    assert m.sum() == a["area"], (m.sum(), a["area"])
    assert ((depth > 0) == full).all(), f"frame {k}: depth not set exactly on mask"
    assert not (visib & ~full).any(), f"frame {k}: mask_visib outside mask"

# BOP's per-scene COCO file names images relative to the scene folder.
scene_coco = COCO(os.path.join(scene_dir, "scene_gt_coco.json"))
for img in scene_coco.dataset["images"]:
    assert os.path.isfile(os.path.join(scene_dir, img["file_name"])), img["file_name"]


def evaluate(iou_type, results):
    dt = gt.loadRes(results)
    e = COCOeval(gt, dt, iou_type)
    if iou_type == "keypoints":
        e.params.kpt_oks_sigmas = np.array(cat["kpt_oks_sigmas"])
    e.evaluate()
    e.accumulate()
    e.summarize()
    ap = e.stats[0]
    print(f"COCOeval {iou_type}: AP {ap:.3f}")
    assert abs(ap - 1.0) < 1e-9, f"{iou_type}: AP {ap}"


evaluate(
    "keypoints",
    [{"image_id": a["image_id"], "category_id": 1, "keypoints": a["keypoints"], "score": 1.0}
     for a in anns],
)
segm = []
for a in anns:
    h, w = a["segmentation"]["size"]
    rle = mask_utils.frPyObjects(a["segmentation"], h, w)
    rle["counts"] = rle["counts"].decode("ascii")
    segm.append({"image_id": a["image_id"], "category_id": 1, "segmentation": rle, "score": 1.0})
evaluate("segm", segm)
evaluate(
    "bbox",
    [{"image_id": a["image_id"], "category_id": 1, "bbox": a["bbox"], "score": 1.0} for a in anns],
)
print(f"pycocotools: {len(anns)} annotations, masks equal mask_visib, AP 1.0 for keypoints, segm, bbox")
