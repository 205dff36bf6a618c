from mjx_landing.cli import main

raise SystemExit(main())
