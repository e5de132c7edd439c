"""Write the console server's OpenAPI document (JSON) to the path given (default stdout).

Used by ``npm run gen:api`` (then ``openapi-typescript`` makes ``src/api/schema.d.ts``) and by
``tests/e2e/test_api_schema_fresh.py``, which fails when the committed schema is stale.
The app is built on a throw-away data directory (dev mode, no database touched).
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path


def openapi_document() -> dict[str, object]:
    from backend.core.settings import Settings
    from backend.main import create_app

    with tempfile.TemporaryDirectory() as tmp:
        settings = Settings(mode="dev", data_dir=Path(tmp), static_dir=Path(tmp) / "no-spa")
        doc: dict[str, object] = create_app(settings).openapi()
        return doc


def main(argv: list[str]) -> int:
    text = json.dumps(openapi_document(), indent=1, sort_keys=True) + "\n"
    if len(argv) > 1:
        out = Path(argv[1])
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
