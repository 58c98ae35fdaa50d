"""FlowMaps: VAE, map encoder, CDiT flow matching, training and sampling."""
