"""Pictures of results: the HTML report (``html``), the PNG figures (``png``), their shared data
preparation (``data``) and colours (``style``)."""
