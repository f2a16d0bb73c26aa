# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Hand crops of every person
#
# Sample 50x50 binary hand crops (paper §5.1: side b = K/d, K = 60, threshold T = 0.2 m)
# of open and closed hands for every person in the ingested dataset, plus how many frames
# could not be cropped and why. Reads `dataset/derived/hands` (run `make ingest`).

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from pipeline.hands_dataset import read_hands

root = Path.cwd()
while not (root / "pyproject.toml").exists() and root != root.parent:
    root = root.parent
hands = read_hands(root / "dataset" / "derived" / "hands")
frames, index = hands.frames, hands.index
print(f"{len(index)} frames, {index.valid.sum()} valid, "
      f"{index.participant.nunique()} people, {index.groupby(['participant', 'episode']).ngroups}"
      " episodes")

# %%
index.groupby("participant").agg(frames=("row", "size"), valid=("valid", "mean"),
                                 closed=("label", lambda s: (s == 1).mean()),
                                 crop_px=("side_px", "mean"),
                                 hand_fraction=("hand_fraction", "mean")).round(3)

# %%
index.loc[~index.valid, "reason"].value_counts()

# %%
n_show = 6
people = sorted(index.participant.unique())
rng = np.random.default_rng(0)
fig, axes = plt.subplots(len(people), 2 * n_show, figsize=(2 * n_show * 0.9, len(people) * 1.0))
for r, person in enumerate(people):
    for s, (label, name) in enumerate(((0, "open"), (1, "closed"))):
        rows = index.row[(index.participant == person) & index.valid & (index.label == label)]
        pick = rng.choice(rows.to_numpy(), size=min(n_show, len(rows)), replace=False)
        for c in range(n_show):
            ax = axes[r, s * n_show + c]
            ax.set_xticks([])
            ax.set_yticks([])
            if c < len(pick):
                ax.imshow(frames[pick[c]], cmap="gray", vmin=0, vmax=1)
            if r == 0 and c == 0:
                ax.set_title(name, loc="left", fontsize=9)
        axes[r, 0].set_ylabel(person, rotation=0, labelpad=22, fontsize=9)
fig.suptitle("open (left) and closed (right) hand crops, random valid frames", fontsize=10)
plt.tight_layout()

# %% [markdown]
# Hand-pixel fraction by state: a single-number baseline separates the states only
# partly, which is why a learned classifier is needed.

# %%
fig, ax = plt.subplots(figsize=(6, 3))
for label, name in ((0, "open"), (1, "closed")):
    ax.hist(index.hand_fraction[index.valid & (index.label == label)], bins=60, alpha=0.6,
            label=name, density=True)
ax.set_xlabel("fraction of hand pixels in the crop")
ax.legend()
plt.tight_layout()
