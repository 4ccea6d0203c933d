"""Regenerate schemas/messages_pb2.py(.pyi) from schemas/proto (needs grpcio-tools).

Run: .venv/bin/python scripts/gen_schemas.py [--check]
With --check, exits 1 when the committed code differs from a fresh build.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from grpc_tools import protoc

ROOT = Path(__file__).resolve().parents[1]
PROTO = "tlog/v1/messages.proto"


def generate(out: Path) -> None:
    inc = Path(protoc.__file__).parent / "_proto"
    rc = protoc.main(
        ["protoc", f"-I{ROOT / 'schemas' / 'proto'}", f"-I{inc}", f"--python_out={out}", f"--pyi_out={out}", PROTO]
    )
    if rc != 0:
        raise SystemExit(f"protoc failed ({rc})")


def main() -> int:
    check = "--check" in sys.argv
    with tempfile.TemporaryDirectory() as tmp:
        generate(Path(tmp))
        stale = []
        for ext in ("py", "pyi"):
            new = Path(tmp) / f"tlog/v1/messages_pb2.{ext}"
            dst = ROOT / "schemas" / f"messages_pb2.{ext}"
            if check:
                if not dst.exists() or dst.read_text() != new.read_text():
                    stale.append(dst.name)
            else:
                shutil.copy(new, dst)
        if stale:
            print(f"stale generated schema code: {', '.join(stale)}; run scripts/gen_schemas.py")
            return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
