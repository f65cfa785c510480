from rpfd.cli import main

raise SystemExit(main())
