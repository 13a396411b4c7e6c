from gliderlog.cli import main

raise SystemExit(main())
