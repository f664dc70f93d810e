"""G-code: post-processors (``post``: one shared core, one small module per dialect), the lexer
(``parser``), ``verify`` and the check of a written program (``checks``)."""
