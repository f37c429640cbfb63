"""Train the learned gauge detector (issue #12, part 3): render the data, train the CNN, calibrate, measure.

    OMP_NUM_THREADS=1 .venv/bin/python scripts/train_cnn_detector.py          # defaults: as committed

1. Renders the hand camera over the gauge cell, normal and abnormal, with scene perturbations
   (:class:`laqbl_rl.detectors.dataset.ScenePerturbation`): train / val / test of 4000 / 1000 / 1000 images,
   seeds 0 / 1 / 2, cached under ``runs/cnn_detector/data/``.
2. Trains :class:`~laqbl_rl.detectors.model.GaugeCNN` with cross-entropy, a fresh capture perturbation
   (:class:`~laqbl_rl.transforms.cnn_detector.CaptureModel`: good or poor camera conditions, 1/2 each) per
   image and epoch; val and test are captured once (seeds 101, 102; conditions alternating).
3. Temperature scaling on val (``--no-temperature``: T = 1).
4. Measures accuracy, ECE (15 bins), NLL, Brier on test (per condition), and on what the env's detector
   sees: the env's own gauge image (``render_cell_table``), normal and abnormal, through the detector
   transform's capture draws in each condition.
5. Writes the checkpoint (weights only), ``docs/results/cnn_detector.json``, the reliability plot and a
   sheet of sample images.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch


def reliability_plot(panels, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(panels), figsize=(4.6 * len(panels), 6.4), squeeze=False,
                             gridspec_kw={"height_ratios": [3, 1.2]})
    for j, (title, bins, stats) in enumerate(panels):
        edges = np.asarray(bins["edges"])
        mids, width = (edges[:-1] + edges[1:]) / 2, edges[1] - edges[0]
        acc, conf, count = (np.asarray(bins[k], dtype=float) for k in ("accuracy", "confidence", "count"))
        ax = axes[0, j]
        ax.plot([0, 1], [0, 1], "k--", lw=1, label="perfect calibration")
        ok = count > 0
        ax.bar(mids[ok], acc[ok], width=width * 0.95, color="tab:blue", edgecolor="k", lw=0.5, label="accuracy")
        ax.plot(conf[ok], acc[ok], "o", color="tab:red", ms=4, label="(mean confidence, accuracy)")
        for m, a, f in zip(mids[ok], acc[ok], conf[ok]):
            ax.plot([m, f], [a, a], color="tab:red", lw=1)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.02)
        ax.set_ylabel("accuracy in bin")
        ax.set_title(f"{title}\nacc {stats['accuracy']:.4f}, ECE {stats['ece']:.4f} (15 bins), n {stats['n']}",
                     fontsize=9)
        ax.legend(loc="upper left", fontsize=8)
        ax2 = axes[1, j]
        ax2.bar(mids, np.maximum(count, 0.8), width=width * 0.95, color="gray", edgecolor="k", lw=0.5)
        ax2.set_yscale("log")
        ax2.set_ylim(0.8, max(2.0, count.max() * 2))
        ax2.set_xlim(0, 1)
        ax2.set_xlabel("confidence (largest softmax probability)")
        ax2.set_ylabel("images")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def sample_sheet(raw: torch.Tensor, captured: torch.Tensor, labels: torch.Tensor, path: Path, n: int = 10) -> None:
    from PIL import Image, ImageDraw

    tiles = []
    for row in (raw[:n].float() / 255.0, captured[:n]):
        tiles.append(np.concatenate([(im.permute(1, 2, 0).numpy() * 255).round().astype(np.uint8) for im in row], 1))
    sheet = Image.fromarray(np.concatenate(tiles, 0)).resize((80 * n * 3, 60 * 2 * 3), Image.NEAREST)
    out = Image.new("RGB", (sheet.width, sheet.height + 16), (255, 255, 255))
    out.paste(sheet, (0, 16))
    d = ImageDraw.Draw(out)
    for i in range(n):
        d.text((i * 240 + 4, 2), "abnormal" if int(labels[i]) else "normal", fill=(0, 0, 0))
    path.parent.mkdir(parents=True, exist_ok=True)
    out.save(path, optimize=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n-train", type=int, default=4000)
    p.add_argument("--n-val", type=int, default=1000)
    p.add_argument("--n-test", type=int, default=1000)
    p.add_argument("--epochs", type=int, default=15)
    p.add_argument("--seed", type=int, default=0, help="training seed (network init, batches, capture draws)")
    p.add_argument("--env-draws", type=int, default=2000, help="capture draws per reading of the env's image")
    p.add_argument("--no-temperature", action="store_true", help="skip temperature scaling (T = 1)")
    p.add_argument("--cache-dir", default="runs/cnn_detector/data")
    p.add_argument("--checkpoint", default="docs/checkpoints/cnn_detector.pt")
    p.add_argument("--results", default="docs/results/cnn_detector.json")
    p.add_argument("--figure", default="docs/figures/cnn_detector_reliability.png")
    p.add_argument("--samples", default="docs/figures/cnn_detector_samples.png")
    args = p.parse_args(argv)
    torch.set_num_threads(1)

    from laqbl_rl.detectors import calibration, dataset, save_detector
    from laqbl_rl.detectors.train import TrainSettings, capture_fixed, predict_logits, train_detector
    from laqbl_rl.envs.pipe import GAUGE_CELL, GRID_COLS, PipeLTLEnv, render_cell_table
    from laqbl_rl.transforms.cnn_detector import CNN, CNN_POOR, GOOD_CAPTURE, POOR_CAPTURE, CNNDetector

    t0 = time.time()
    scene_pz, captures = dataset.ScenePerturbation(), (GOOD_CAPTURE, POOR_CAPTURE)
    splits = {name: dataset.load_or_render(n, seed, args.cache_dir, scene_pz)
              for name, n, seed in (("train", args.n_train, 0), ("val", args.n_val, 1), ("test", args.n_test, 2))}
    t_data = time.time() - t0
    sizes = ", ".join(f"{k} {len(v['labels'])}" for k, v in splits.items())
    print(f"data: {sizes} ({t_data:.0f} s)")
    val_x, _ = capture_fixed(splits["val"]["images"], captures, 101)
    test_x, test_poor = capture_fixed(splits["test"]["images"], captures, 102)
    settings = TrainSettings(epochs=args.epochs, seed=args.seed)
    t1 = time.time()
    model, history = train_detector(splits["train"]["images"], splits["train"]["labels"], captures, settings,
                                    val=(val_x, splits["val"]["labels"]))
    t_train = time.time() - t1
    val_logits = predict_logits(model, val_x, calibrated=False)
    temperature = 1.0 if args.no_temperature else calibration.fit_temperature(val_logits, splits["val"]["labels"])
    test_logits = predict_logits(model, test_x, calibrated=False)
    y_test = splits["test"]["labels"]
    test_raw = calibration.summary(torch.softmax(test_logits, -1), y_test)
    model.temperature.fill_(temperature)
    test_probs = torch.softmax(test_logits / temperature, -1)
    test = {"all": calibration.summary(test_probs, y_test),
            "good": calibration.summary(test_probs[~test_poor], y_test[~test_poor]),
            "poor": calibration.summary(test_probs[test_poor], y_test[test_poor])}
    test_bins = {k: calibration.reliability_bins(test_probs[m], y_test[m])
                 for k, m in (("all", torch.ones_like(test_poor)), ("good", ~test_poor), ("poor", test_poor))}

    # what the env's detector sees: the env's own gauge image through the transform's capture draws
    table = render_cell_table()
    gauge = GAUGE_CELL[0] * GRID_COLS + GAUGE_CELL[1]
    det = CNNDetector(PipeLTLEnv.propositions, PipeLTLEnv.uncertain_groups, model, capture=captures[0],
                      poor_capture=captures[1], seed=12345)
    env, env_bins, clean = {}, {}, {}
    for cond_name, cond in (("good", CNN), ("poor", CNN_POOR)):
        probs, labels = [], []
        for reading in (0, 1):
            img = table[reading, gauge].unsqueeze(0)
            probs.append(det.probabilities(img.expand(args.env_draws, -1, -1, -1),
                                           torch.full((args.env_draws,), cond)))
            labels.append(torch.full((args.env_draws,), reading))
            clean[dataset.CLASSES[reading]] = torch.softmax(model(img.float() / 255.0), -1)[0].tolist()
        probs, labels = torch.cat(probs), torch.cat(labels)
        env[cond_name] = calibration.summary(probs, labels)
        p_true = probs.gather(1, labels.view(-1, 1)).squeeze(1)
        env[cond_name]["p_true_quantiles"] = {str(q): float(p_true.quantile(q)) for q in (0.01, 0.05, 0.25, 0.5)}
        env_bins[cond_name] = calibration.reliability_bins(probs, labels)
    env["clean_image_probs"] = clean

    info = {"temperature": temperature, "test_accuracy": test["all"]["accuracy"], "test_ece": test["all"]["ece"],
            "env_good_accuracy": env["good"]["accuracy"], "env_poor_accuracy": env["poor"]["accuracy"],
            "epochs": args.epochs, "seed": args.seed, "n_train": args.n_train,
            "scene_perturbation": json.dumps(scene_pz.to_dict())}
    ckpt = save_detector(args.checkpoint, model, dataset.CLASSES, tuple(test_x.shape[1:]), *captures, info)
    n_params = sum(p.numel() for p in model.parameters())
    results = {
        "command": "OMP_NUM_THREADS=1 .venv/bin/python scripts/train_cnn_detector.py " + " ".join(argv or []),
        "checkpoint": str(ckpt), "checkpoint_bytes": ckpt.stat().st_size, "parameters": n_params,
        "classes": list(dataset.CLASSES),
        "splits": {"train": {"n": args.n_train, "seed": 0}, "val": {"n": args.n_val, "seed": 1, "capture_seed": 101},
                   "test": {"n": args.n_test, "seed": 2, "capture_seed": 102},
                   "conditions": "train: good or poor with p 1/2 per image and epoch; val/test: alternating"},
        "scene_perturbation": scene_pz.to_dict(),
        "capture": {"good": captures[0].to_dict(), "poor": captures[1].to_dict()},
        "training": {**settings.__dict__, "channels": list(model.channels), "history": history},
        "temperature_scaling": not args.no_temperature, "temperature": temperature,
        "test_uncalibrated": test_raw, "test": test, "test_reliability": test_bins,
        "env_images": env, "env_reliability": env_bins, "env_draws_per_reading": args.env_draws,
        "seconds": {"data": round(t_data, 1), "train": round(t_train, 1)},
    }
    Path(args.results).parent.mkdir(parents=True, exist_ok=True)
    Path(args.results).write_text(json.dumps(results, indent=1) + "\n")
    reliability_plot([("test split, good conditions", test_bins["good"], test["good"]),
                      ("test split, poor conditions", test_bins["poor"], test["poor"]),
                      ("env's gauge image, good conditions", env_bins["good"], env["good"]),
                      ("env's gauge image, poor conditions", env_bins["poor"], env["poor"])], Path(args.figure))
    sample_sheet(splits["test"]["images"], test_x, y_test, Path(args.samples))
    print(json.dumps({"temperature": temperature, "test": test, "test_uncalibrated": test_raw,
                      "env_images": {c: {k: env[c][k] for k in ("accuracy", "ece", "mean_confidence")}
                                     for c in ("good", "poor")},
                      "clean": clean, "parameters": n_params, "checkpoint_bytes": ckpt.stat().st_size}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
