"""The rows of an overlap review page (overlap_cli/html.py), read with the standard library's HTML parser."""

from __future__ import annotations

from html.parser import HTMLParser


class Page(HTMLParser):
    """The rows (each a list of cells: text, data-key, links, images), the summary line, the scripts."""

    def __init__(self):
        super().__init__()
        self.rows, self.summary, self.scripts, self.heads = [], "", [], []
        self._cell = self._in = None

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "tr" and self._in == "tbody":
            self.rows.append({"class": attrs.get("class"), "cells": []})
        elif tag in ("tbody", "thead"):
            self._in = tag
        elif tag == "tr":
            pass
        elif tag == "td":
            self._cell = {"text": "", "key": attrs.get("data-key"), "links": [], "images": []}
            self.rows[-1]["cells"].append(self._cell)
        elif tag == "a" and self._cell is not None:
            self._cell["links"].append(attrs["href"])
        elif tag == "img" and self._cell is not None:
            self._cell["images"].append(attrs["src"])
        elif tag == "p" and attrs.get("id") == "summary":
            self._cell = {"text": "", "links": [], "images": []}
            self._summary = True
        elif tag == "script":
            self.scripts.append(attrs)
        elif tag == "th":
            self.heads.append("")

    def handle_endtag(self, tag):
        if tag == "td":
            self._cell = None
        elif tag == "thead":
            self._in = None
        elif tag == "p" and getattr(self, "_summary", False):
            self.summary, self._cell, self._summary = self._cell["text"], None, False

    def handle_data(self, data):
        if self._cell is not None:
            self._cell["text"] += data
        elif self.heads and self._in == "thead":
            self.heads[-1] += data
