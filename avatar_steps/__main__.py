from avatar_steps.cli import main

raise SystemExit(main())
