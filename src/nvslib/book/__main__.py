"""``python -m nvslib.book``: build the book (:func:`nvslib.book.build.main`)."""

import sys

from .build import main

sys.exit(main())
