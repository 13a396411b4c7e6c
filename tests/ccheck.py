"""The real compliance checks, offline.

`compliance-checker` with `cc-plugin-glider` (the "gliderdac" check) and `cc-plugin-og` (the "og"
check), run through the checker's own CheckSuite on the files the exports write. Two parts of them
reach the network, which neither this machine nor CI has:

* GliderCheck's constructor downloads NCEI's vocabularies (projects, platforms, instruments,
  institutions: an ISO record; and the sea names list). The check is built here without that
  constructor, with the vocabulary tables taken from the copies cc-plugin-glider ships with its own
  tests (tests/data/ncei_metadata.xml and seanames.xml, parsed with the plugin's own XPath); where
  those are absent the tables are empty and the checks that read them (the sea_name part of the
  global attributes, and the LOW-priority NCEI tables check) are left out and named.
* OGChecker.check_variables_og1_url downloads the OG1 vocabulary collection from NERC; it is left
  out. Every other check of both plugins runs as published.
"""

from __future__ import annotations

from importlib import resources
from io import BytesIO

from netCDF4 import Dataset

NETWORK_ONLY = {"og": ["check_variables_og1_url"], "gliderdac": []}


def _glider_tables() -> dict:
    from lxml import etree

    data = resources.files("cc_plugin_glider") / "tests" / "data"
    tables = {"project": [], "platform": [], "instrument": [], "institution": [], "sea_name": None}
    try:
        iso = etree.parse(BytesIO((data / "ncei_metadata.xml").read_bytes()))
        seas = etree.fromstring((data / "seanames.xml").read_bytes())
    except (OSError, etree.XMLSyntaxError):
        return tables
    # the same thesaurus names and XPath as GliderCheck.__init__
    ns = {"gco": "http://www.isotc211.org/2005/gco", "gmd": "http://www.isotc211.org/2005/gmd",
          "gmx": "http://www.isotc211.org/2005/gmx"}
    thesaurus = {"project": "NODC PROJECT NAMES THESAURUS", "platform": "NODC PLATFORM NAMES THESAURUS",
                 "instrument": "Provider Instruments", "institution": "NODC COLLECTING INSTITUTION NAMES THESAURUS"}
    for key, title in thesaurus.items():
        elem = "gco:CharacterString" if key == "instrument" else "gmx:Anchor"
        xpath = (f".//gmd:MD_Keywords[gmd:thesaurusName/gmd:CI_Citation/gmd:title/gco:CharacterString/text()='{title}']"
                 f"/gmd:keyword/{elem}/text()")
        tables[key] = iso.xpath(xpath, namespaces=ns)
    tables["sea_name"] = set(seas.xpath("./seaname/seaname/text()"))
    return tables


_TABLES = None


def offline_glider_check_class():
    """GliderCheck with every method as published and a constructor that does not download."""
    from cc_plugin_glider.glider_dac import GliderCheck

    global _TABLES
    if _TABLES is None:
        _TABLES = _glider_tables()

    class OfflineGliderCheck(GliderCheck):
        def __init__(self, options=None):  # what GliderCheck.__init__ does, less the download
            self.options = options
            self.auth_tables = dict(_TABLES)

    return OfflineGliderCheck


def run(path, spec: str):
    """Run the checker's CheckSuite (as the `compliance-checker` command does) on one file.

    Returns (groups, high, score, skipped): the scored result groups; the HIGH-priority groups that
    did not pass, with their messages (and any check that raised, as its exception); (points, out of)
    over all groups; and the checks left out because they need the network."""
    from compliance_checker.runner import CheckSuite

    from cc_plugin_og.checker import OGChecker

    suite = CheckSuite()
    suite.load_all_available_checkers()
    skip = list(NETWORK_ONLY[spec])
    if spec == "gliderdac":
        CheckSuite.checkers["gliderdac"] = offline_glider_check_class()
        if _TABLES["sea_name"] is None:  # no vocabulary copies: these two raise, so they are named and left out
            skip += ["check_global_attributes", "check_ncei_tables"]
    else:
        CheckSuite.checkers["og"] = OGChecker
    with Dataset(str(path)) as ds:
        (groups, errors), = suite.run_all(ds, [spec], skip_checks=skip).values()
    high = [(g.name, g.msgs) for g in groups if g.weight == 3 and _failed(g)]
    high += [(name, [repr(exc)]) for name, (exc, _) in errors.items()]
    points = [_value(g) for g in groups]
    return groups, high, (sum(p[0] for p in points), sum(p[1] for p in points)), skip


def _value(r):
    v = r.value
    if isinstance(v, tuple):
        return v
    return (1, 1) if v else (0, 1)


def _failed(r) -> bool:
    got, out_of = _value(r)
    return got < out_of
