"""``python -m chapters.ch3``: the chapter's command line, generated from its configuration."""

from . import CHAPTER

if __name__ == "__main__":
    raise SystemExit(CHAPTER.main())
