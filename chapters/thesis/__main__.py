"""``python -m chapters.thesis``: every chapter, then the top-level report (figures/thesis/)."""

from . import CHAPTER

if __name__ == "__main__":
    raise SystemExit(CHAPTER.main())
