"""``python -m chapters.sweep``: the sweep's command line, generated from its configuration."""

from . import CHAPTER

if __name__ == "__main__":
    raise SystemExit(CHAPTER.main())
