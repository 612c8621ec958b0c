"""The part graph of one layer as a PNG (matplotlib and networkx; no Graphviz needed): its parts,
the removed ones filled, the parts of other layers that an edge comes from drawn grey, and every
edge labelled with its rules."""
from __future__ import annotations

from collections.abc import Iterable
from io import BytesIO
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import networkx as nx
from matplotlib.patches import FancyArrowPatch, Patch

from engine.atomic_file import write_bytes_atomic
from engine.graph.edge import Edge
from engine.pack.model import Pack
from engine.scene.model import PartInstance

# how each kind of node is drawn: fill, outline, line style, text colour, legend entry
NODE_STYLES = {"removed": ("#d9ead3", "#2c3e50", "-", "black", "removed"),
               "present": ("#ffffff", "#2c3e50", "-", "black", "still in the device"),
               "outside": ("#eeeeee", "#7f8c8d", "--", "#7f8c8d", "part of another layer")}
RANK_GAP, ROW_GAP = 3.2, 1.0  # layout units between precedence ranks and between parts of one rank


def layer_graph(pack: Pack, layer: str, parts: Iterable[PartInstance], edges: Iterable[Edge],
                removed: set[str]) -> nx.DiGraph:
    """The layer's parts among ``parts`` (``removed``, ``label``, ``outside=False``), the parts of
    other layers with an edge into it (``outside=True``, the label naming their layer), and the
    edges among them (``rules``): what the PNG draws. An edge from or to a part not among
    ``parts`` is left out."""
    known = {p.id: p for p in parts}
    graph = nx.DiGraph()
    for part in sorted(known.values(), key=lambda p: p.id):
        if pack.labels[part.label].layer == layer:
            graph.add_node(part.id, label=part.label, removed=part.id in removed, outside=False)
    mine = set(graph.nodes)
    for edge in edges:
        if edge.target not in mine or edge.source not in known:
            continue
        if edge.source not in graph:
            source = known[edge.source].label
            graph.add_node(edge.source, label=f"{source} ({pack.labels[source].layer})",
                           removed=edge.source in removed, outside=True)
        graph.add_edge(edge.source, edge.target, rules=", ".join(edge.rules))
    return graph


def ranks(graph: nx.DiGraph) -> dict[str, int]:
    """Each part's precedence rank: 0 for parts nothing comes before, else one more than the
    highest rank before it (parts on a cycle share one rank, so a cyclic graph still draws)."""
    condensed = nx.condensation(graph)
    rank_of_component: dict[int, int] = {}
    for rank, components in enumerate(nx.topological_generations(condensed)):
        rank_of_component.update((c, rank) for c in components)
    return {node: rank_of_component[c] for node, c in condensed.graph["mapping"].items()}


def draw_layer_graph(graph: nx.DiGraph, path: Path, title: str) -> None:
    """Draw ``graph`` (from ``layer_graph``) left to right by precedence rank, written whole to ``path``."""
    rank = ranks(graph)
    by_rank: dict[int, list[str]] = {}
    for node in sorted(graph.nodes):
        by_rank.setdefault(rank[node], []).append(node)
    tallest = max((len(nodes) for nodes in by_rank.values()), default=1)
    position = {node: (r * RANK_GAP, (len(nodes) - 1) / 2 * ROW_GAP - i * ROW_GAP)
                for r, nodes in by_rank.items() for i, node in enumerate(nodes)}
    height = max(3.0, 0.55 * tallest + 1.6)
    fig, ax = plt.subplots(figsize=(max(6.0, 2.6 * len(by_rank) + 1.5), height))
    try:
        nx.draw_networkx_edge_labels(graph, position, ax=ax, font_size=6, font_color="#34495e", rotate=False,
                                     edge_labels={(a, b): d["rules"] for a, b, d in graph.edges(data=True)},
                                     bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.8})
        kinds = {node: _kind(data) for node, data in graph.nodes(data=True)}
        boxes = {}
        for node, data in graph.nodes(data=True):
            fill, outline, line, text, _ = NODE_STYLES[kinds[node]]
            label = ax.text(*position[node], f"{node}\n{data['label']}", ha="center", va="center", fontsize=7,
                            color=text, zorder=3,
                            bbox={"boxstyle": "round,pad=0.3", "fc": fill, "ec": outline, "linestyle": line})
            boxes[node] = label.get_bbox_patch()
        for a, b in graph.edges:  # drawn after the boxes (zorder), so each arrow runs from box edge to box edge
            ax.add_patch(FancyArrowPatch(position[a], position[b], patchA=boxes[a], patchB=boxes[b], shrinkA=1,
                                         shrinkB=1, arrowstyle="-|>", mutation_scale=9, color="#7f8c8d", lw=0.8,
                                         zorder=4))
        if not graph:
            ax.text(0.5, 0.5, "no part of this layer was seen", transform=ax.transAxes, ha="center",
                    va="center", fontsize=10, color="#7f8c8d")
        if position:
            xs, ys = [x for x, _ in position.values()], [y for _, y in position.values()]
            ax.set_xlim(min(xs) - RANK_GAP / 2, max(xs) + RANK_GAP / 2)
            ax.set_ylim(min(ys) - ROW_GAP, max(ys) + ROW_GAP)
        ax.set_title(title, fontsize=10)
        ax.axis("off")
        legend = [Patch(fc=fill, ec=outline, ls=line, label=label)
                  for kind, (fill, outline, line, _, label) in NODE_STYLES.items() if kind in kinds.values()]
        if legend:
            fig.legend(handles=legend, loc="lower center", ncol=len(legend), frameon=False, fontsize=8)
        fig.subplots_adjust(left=0.02, right=0.98, top=1 - 0.5 / height, bottom=0.45 / height)  # no second draw
        png = BytesIO()
        fig.savefig(png, dpi=110, format="png")
    finally:
        plt.close(fig)
    write_bytes_atomic(path, png.getvalue())


def _kind(node: dict[str, object]) -> str:
    return "outside" if node["outside"] else "removed" if node["removed"] else "present"
