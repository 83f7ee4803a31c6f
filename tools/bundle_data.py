"""Rebuild the package's compressed copy of the real data from a reference data folder.

A maintainer's tool, not part of the package: the bundle it writes is committed.
Each file becomes ``<relative path>.xz`` under ``src/stratxplore/data/bundled``; the checksums
of the original (uncompressed) files travel in ``SHA256SUMS`` so ``stratxplore data check``
can verify what it decompresses.

    python tools/bundle_data.py --source DATA

``DATA`` holds ``connectivity/``, ``r2r/``, ``objects/``, ``reverie/`` and a ``SHA256SUMS`` of their files (the layout
described in ``docs/architecture.md``).
"""

import argparse
import hashlib
import lzma
from pathlib import Path

FOLDERS = ("connectivity", "r2r", "objects", "reverie")
BUNDLE = Path(__file__).resolve().parents[1] / "src" / "stratxplore" / "data" / "bundled"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--source", type=Path, required=True, help="the reference data folder")
    args = parser.parse_args()

    sums = {}
    for line in (args.source / "SHA256SUMS").read_text().splitlines():
        if line and not line.startswith("#"):
            digest, rel = line.split(maxsplit=1)
            sums[rel] = digest

    kept = []
    for rel, digest in sorted(sums.items()):
        if rel.split("/")[0] not in FOLDERS or rel.endswith("README.md"):
            continue
        raw = (args.source / rel).read_bytes()
        if hashlib.sha256(raw).hexdigest() != digest:
            raise SystemExit(f"{args.source / rel}: checksum does not match SHA256SUMS; refusing to bundle it")
        out = BUNDLE / (rel + ".xz")
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(lzma.compress(raw, preset=9 | lzma.PRESET_EXTREME))
        kept.append(f"{digest}  {rel}")
    (BUNDLE / "SHA256SUMS").write_text("# sha256 of the uncompressed files\n" + "\n".join(kept) + "\n")
    total = sum(p.stat().st_size for p in BUNDLE.rglob("*.xz"))
    print(f"bundled {len(kept)} files, {total / 1e6:.1f} MB compressed, into {BUNDLE}")


if __name__ == "__main__":
    main()
