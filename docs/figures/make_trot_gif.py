"""Regenerates ``docs/figures/trot.gif``, the README's picture: the pure RF-MPC baseline of
``Panther/Trot-v0`` in PyBullet, 4 s from the stand, every second frame of the 25 Hz decisions.

    python docs/figures/make_trot_gif.py
"""

from pathlib import Path

import gymnasium
import numpy as np
from PIL import Image

import envs  # noqa: F401 - registers the ids

SECONDS, EVERY = 4.0, 2
OUT = Path(__file__).with_name("trot.gif")


def main() -> None:
    env = gymnasium.make("Panther/Trot-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frames = [env.render()]
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    for step in range(round(SECONDS / env.unwrapped.decision_period_s)):
        env.step(zero)
        if step % EVERY == EVERY - 1:
            frames.append(env.render())
    env.close()
    images = [Image.fromarray(frame).quantize(colors=64) for frame in frames]
    period_ms = round(1000 * EVERY * env.unwrapped.decision_period_s)
    images[0].save(OUT, save_all=True, append_images=images[1:], duration=period_ms, loop=0, optimize=True)
    print(f"wrote {OUT} ({len(images)} frames, {OUT.stat().st_size / 1024:.0f} KiB)")


if __name__ == "__main__":
    main()
