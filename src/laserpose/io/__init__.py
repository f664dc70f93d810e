"""Files in and out: the CL readers behind one registry (``readers``: ``clcsv``, ``apt``), the axes
CSV and summary JSON (``writers``), the fixed-decimal text formatter that they and the NC
post-processors use (``textfmt``), and reading and atomic writing of files (``files``)."""
