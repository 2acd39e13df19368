"""Reports to hand round: a recording, or a site over a date range, as one HTML document that prints
well on A4 (print CSS) and holds its pictures (key frames and charts as data URIs), so the file sent
by mail or kept with a study's notes needs no server and no network.

``facts`` turns the engine's ``groupmood.analysis/2`` document (what ``analyze --json`` writes and
``export.json`` serves) into what a report says, caveats included; ``charts`` draws the timeline and
the days with matplotlib; ``render`` fills ``templates/report.html``; ``load`` reads a recording or a
site from the database.
"""
