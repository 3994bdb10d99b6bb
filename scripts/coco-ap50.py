#!/usr/bin/env python3
"""AP at IoU 0.5 of `trepan eval --detections FILE` by pycocotools, to check trepan's own figure.

    pip install pycocotools
    trepan eval --model DIR --data DATA --detections dets.json
    scripts/coco-ap50.py DATA/annotations.json dets.json [--limit N]

--limit N scores only the dataset's first N images, as `trepan eval --limit N` reads them.
pycocotools interpolates precision at 101 recall points where trepan takes the area under the
whole precision envelope (VOC's all-point AP), so the two can differ by a fraction of a point.
"""

import argparse
import contextlib
import io
import json
import sys


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("truth", help="the dataset's annotations.json")
    parser.add_argument("results", help="the file `trepan eval --detections` wrote")
    parser.add_argument("--limit", type=int, help="only the first N images")
    args = parser.parse_args()
    try:
        from pycocotools.coco import COCO
        from pycocotools.cocoeval import COCOeval
    except ImportError:
        sys.exit("pycocotools is not installed: pip install pycocotools")
    with open(args.truth) as f:
        truth = json.load(f)
    image_ids = [im["id"] for im in truth["images"]][: args.limit]
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO(args.truth)
        with open(args.results) as f:
            results = json.load(f)
        dt = gt.loadRes(results) if results else COCO()
        evaluation = COCOeval(gt, dt, "bbox")
        evaluation.params.imgIds = image_ids
        evaluation.evaluate()
        evaluation.accumulate()
        evaluation.summarize()
    # stats[1]: AP at IoU 0.5, all areas, up to 100 detections per image.
    print(f"pycocotools AP@0.5 {100 * evaluation.stats[1]:.1f} over {len(image_ids)} images")


if __name__ == "__main__":
    main()
