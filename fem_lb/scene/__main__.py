"""``python -m fem_lb.scene [FILE]``: write the scene format's JSON Schema (default: stdout)."""

from fem_lb.scene.schema import main

raise SystemExit(main())
