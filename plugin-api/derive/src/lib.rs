//! The derive macros of `eima-plugin-api` (use them through it: they name its
//! items by absolute path).
//!
//! `#[derive(Attributes)]` declares a component's attributes once, on a
//! plain struct: each named field is one attribute, its type the attribute's
//! type, its doc comment the attribute's documentation, and `#[attr(…)]`
//! its unit, range, length, choices and default. The derive writes the
//! schema, the parsing into the struct, and the set-by-index the runtime's
//! slow interface uses while running.
//!
//! ```ignore
//! #[derive(eima_plugin_api::Attributes)]
//! pub struct Speeds {
//!     /// Speed limit of the tool centre point.
//!     #[attr(unit = "m/s", range = (1e-4, 5.5), default = 0.10)]
//!     pub max_linear_speed: f64,
//!     /// Waypoints, x y z each.
//!     #[attr(unit = "m", tuple = 3, default = [])]
//!     pub positions: Vec<f64>,
//!     /// Samples averaged.
//!     #[attr(range = (1, 100), default = 8)]
//!     pub samples: u32,
//! }
//! ```
//!
//! Keys of `#[attr(…)]`, each optional:
//! - `unit = "m/s"`;
//! - `range = (min, max)`: inclusive, for a number, an integer, or each
//!   element of a vector;
//! - `tuple = 3`: a vector's length must be a multiple of 3;
//! - `default = expr`: a value of the field's type (a string literal for a
//!   `String`, an array for a `Vec<f64>`); without it the attribute is
//!   required;
//! - `choices = ["a", "b"]`: a text attribute from a closed set;
//! - `file`: a text attribute that names a file, which the runtime resolves
//!   against the manifest's folder when it is relative;
//! - `name = "…"`: the attribute's name, when it is not the field's.

use proc_macro::TokenStream;
use proc_macro2::TokenStream as Tokens;
use quote::{ToTokens, quote};
use syn::{Data, DeriveInput, Expr, Fields, LitStr, parse_macro_input, spanned::Spanned};

/// Implements `eima_plugin_api::Attributes` for a struct with named fields
/// (see the crate docs).
#[proc_macro_derive(Attributes, attributes(attr))]
pub fn derive_attributes(input: TokenStream) -> TokenStream {
    let input = parse_macro_input!(input as DeriveInput);
    match expand(&input) {
        Ok(t) => t.into(),
        Err(e) => e.to_compile_error().into(),
    }
}

/// One field's declaration.
struct Field {
    ident: syn::Ident,
    ty: syn::Type,
    name: String,
    doc: String,
    unit: Option<LitStr>,
    range: Option<(Expr, Expr)>,
    tuple: Option<Expr>,
    default: Option<Expr>,
    choices: Vec<LitStr>,
    file: bool,
}

fn field(f: &syn::Field) -> syn::Result<Field> {
    let ident = f.ident.clone().ok_or_else(|| syn::Error::new(f.span(), "attributes are named fields"))?;
    let mut out = Field {
        name: ident.to_string(),
        ident,
        ty: f.ty.clone(),
        doc: String::new(),
        unit: None,
        range: None,
        tuple: None,
        default: None,
        choices: Vec::new(),
        file: false,
    };
    for a in &f.attrs {
        if a.path().is_ident("doc") {
            if let syn::Meta::NameValue(nv) = &a.meta
                && let Expr::Lit(syn::ExprLit { lit: syn::Lit::Str(s), .. }) = &nv.value
            {
                let line = s.value();
                let line = line.trim();
                if line.is_empty() {
                    continue; // a paragraph break: one space, as between lines
                }
                if !out.doc.is_empty() {
                    out.doc.push(' ');
                }
                out.doc.push_str(line);
            }
            continue;
        }
        if !a.path().is_ident("attr") {
            continue;
        }
        a.parse_nested_meta(|meta| {
            if meta.path.is_ident("unit") {
                out.unit = Some(meta.value()?.parse()?);
            } else if meta.path.is_ident("name") {
                out.name = meta.value()?.parse::<LitStr>()?.value();
            } else if meta.path.is_ident("tuple") {
                out.tuple = Some(meta.value()?.parse()?);
            } else if meta.path.is_ident("default") {
                out.default = Some(meta.value()?.parse()?);
            } else if meta.path.is_ident("range") {
                let tuple: syn::ExprTuple = meta.value()?.parse()?;
                let mut elems = tuple.elems.into_iter();
                match (elems.next(), elems.next(), elems.next()) {
                    (Some(lo), Some(hi), None) => out.range = Some((lo, hi)),
                    _ => return Err(meta.error("`range = (min, max)`")),
                }
            } else if meta.path.is_ident("choices") {
                let array: syn::ExprArray = meta.value()?.parse()?;
                for e in array.elems {
                    match e {
                        Expr::Lit(syn::ExprLit { lit: syn::Lit::Str(s), .. }) => out.choices.push(s),
                        other => return Err(syn::Error::new(other.span(), "choices are string literals")),
                    }
                }
            } else if meta.path.is_ident("file") {
                out.file = true;
            } else {
                return Err(meta.error("unknown key: unit, range, tuple, default, choices, file or name"));
            }
            Ok(())
        })?;
    }
    Ok(out)
}

fn spec(f: &Field) -> Tokens {
    let (name, ty, doc) = (&f.name, &f.ty, &f.doc);
    let unit = f.unit.as_ref().map_or_else(|| quote!(""), ToTokens::to_token_stream);
    let mut t = quote! {
        ::eima_plugin_api::AttrSpec::of::<#ty>(#name, #unit).doc(#doc)
    };
    if let Some(n) = &f.tuple {
        t = quote! { #t.tuple(#n) };
    }
    if let Some((lo, hi)) = &f.range {
        t = quote! { #t.range((#lo) as f64, (#hi) as f64) };
    }
    if !f.choices.is_empty() {
        let c = &f.choices;
        t = quote! { #t.choices(&[#(#c),*]) };
    }
    if f.file {
        t = quote! { #t.file() };
    }
    if let Some(d) = &f.default {
        t = quote! {
            #t.default_value(::eima_plugin_api::__private::default_of::<#ty, _>(#d))
        };
    }
    t
}

fn expand(input: &DeriveInput) -> syn::Result<Tokens> {
    let Data::Struct(data) = &input.data else {
        return Err(syn::Error::new(input.span(), "#[derive(Attributes)] is for structs with named fields"));
    };
    let fields = match &data.fields {
        Fields::Named(named) => named.named.iter().map(field).collect::<syn::Result<Vec<_>>>()?,
        Fields::Unit => Vec::new(),
        Fields::Unnamed(_) => {
            return Err(syn::Error::new(input.span(), "#[derive(Attributes)] is for structs with named fields"));
        }
    };
    let ident = &input.ident;
    let (impl_generics, ty_generics, where_clause) = input.generics.split_for_impl();
    let specs: Vec<Tokens> = fields.iter().map(spec).collect();
    let read: Vec<Tokens> = fields
        .iter()
        .map(|f| {
            let (id, name, ty) = (&f.ident, &f.name, &f.ty);
            quote! { #id: ::eima_plugin_api::__private::attribute::<#ty>(set, #name)? }
        })
        .collect();
    let set: Vec<Tokens> = fields
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let (id, name, ty) = (&f.ident, &f.name, &f.ty);
            quote! { #i => self.#id = ::eima_plugin_api::__private::value::<#ty>(#name, value)? }
        })
        .collect();
    let construct = match &data.fields {
        Fields::Unit => quote! { Self },
        _ => quote! { Self { #(#read),* } },
    };
    Ok(quote! {
        impl #impl_generics ::eima_plugin_api::Attributes for #ident #ty_generics #where_clause {
            fn schema() -> ::std::vec::Vec<::eima_plugin_api::AttrSpec> {
                ::std::vec![#(#specs),*]
            }

            fn from_set(set: &::eima_plugin_api::AttributeSet) -> ::core::result::Result<Self, ::eima_plugin_api::PluginError> {
                let _ = set;
                ::core::result::Result::Ok(#construct)
            }

            fn set(&mut self, index: usize, value: &::eima_plugin_api::AttrValue) -> ::core::result::Result<(), ::eima_plugin_api::PluginError> {
                let _ = value;
                match index {
                    #(#set,)*
                    _ => return ::core::result::Result::Err(::eima_plugin_api::PluginError::new(::std::format!("no attribute at index {index}"))),
                }
                #[allow(unreachable_code)]
                ::core::result::Result::Ok(())
            }
        }
    })
}
