"""Where the data files come from: the compressed copy inside the package, or an external folder.

Both have the layout of the reference data (``connectivity/``, ``r2r/``, ``objects/``, ``reverie/``, ``SHA256SUMS``;
``docs/architecture.md``). The external folder is
chosen with ``--data-root`` or the ``STRATXPLORE_DATA_ROOT`` environment variable; its files may be plain or
``.xz``-compressed.
"""

import hashlib
import json
import lzma
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import DataError

BUNDLED = Path(__file__).resolve().parent / "bundled"
DATA_ROOT_ENV = "STRATXPLORE_DATA_ROOT"


@dataclass(frozen=True)
class DataSource:
    root: Path
    bundled: bool

    @classmethod
    def resolve(cls, root: str | os.PathLike | None = None) -> "DataSource":
        """The explicit ``root``, else ``$STRATXPLORE_DATA_ROOT``, else the bundled copy."""
        root = root or os.environ.get(DATA_ROOT_ENV) or None
        if root is None:
            return cls(BUNDLED, bundled=True)
        root = Path(root).expanduser().resolve()
        if not root.is_dir():
            raise DataError(str(root), None, "data root is not a folder")
        return cls(root, bundled=False)

    def __str__(self) -> str:
        return f"bundled data ({self.root})" if self.bundled else str(self.root)

    def path(self, rel: str) -> Path:
        """The file behind ``rel`` (plain or .xz); raises DataError naming it if neither exists."""
        plain, packed = self.root / rel, self.root / (rel + ".xz")
        if plain.is_file():
            return plain
        if packed.is_file():
            return packed
        raise DataError(str(plain), None, "file not found")

    def exists(self, rel: str) -> bool:
        return (self.root / rel).is_file() or (self.root / (rel + ".xz")).is_file()

    def read_bytes(self, rel: str) -> bytes:
        path = self.path(rel)
        if path.suffix != ".xz":
            return path.read_bytes()
        try:
            return lzma.decompress(path.read_bytes())
        except lzma.LZMAError as err:
            raise DataError(str(path), None, f"corrupt xz archive ({err})") from None

    def read_json(self, rel: str) -> Any:
        return _parse_json(self.read_bytes(rel), str(self.path(rel)))

    def checksums(self) -> dict[str, str]:
        """Expected sha256 of each uncompressed file, from the root's SHA256SUMS (else the bundled one)."""
        sums = self.root / "SHA256SUMS"
        if not sums.is_file():
            sums = BUNDLED / "SHA256SUMS"
        out = {}
        for line in sums.read_text().splitlines():
            if line.strip() and not line.startswith("#"):
                digest, rel = line.split(maxsplit=1)
                out[rel.strip()] = digest
        return out

    def sha256(self, rel: str) -> str:
        return hashlib.sha256(self.read_bytes(rel)).hexdigest()

    def scans(self) -> list[str]:
        """Scan ids listed in ``connectivity/scans.txt``."""
        return [s.strip() for s in self.read_bytes("connectivity/scans.txt").decode().split() if s.strip()]


def _parse_json(raw: bytes, where: str) -> Any:
    try:
        return json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DataError(where, None, f"malformed JSON ({err})") from None
